"""Bad world folders get one clear error line naming the file and the field, and exit code 2."""

import json
import shutil

import pytest

from cadence_bullet.cli import main
from cadence_bullet.errors import WorldSpecError
from cadence_bullet.sim.scene import load_world
from cadence_bullet.world.spec import validate_world_dir


@pytest.fixture
def world_copy(tiny_world, tmp_path):
    dst = tmp_path / "w"
    shutil.copytree(tiny_world, dst)
    return dst


def _edit(world_dir, fn):
    path = world_dir / "world.json"
    data = json.loads(path.read_text())
    fn(data)
    path.write_text(json.dumps(data))


def _first(data, kind):
    return next(o for o in data["objects"] if o["kind"] == kind)


CASES = {
    "truncated": (lambda d: None, "not valid JSON"),
    "version": (lambda d: d.update(schema_version=99), "schema_version: expected 1, got 99"),
    "outside": (lambda d: _first(d, "tree")["pose"].update(x=500.0), r"objects\[\d+\].pose: tree at \(500.0"),
    "kind": (lambda d: d["objects"][0].update(kind="castle"), r"objects\[0\].kind: unknown kind 'castle'"),
    "dims": (lambda d: _first(d, "house")["dims"].update(wall_height_m=-1), r"dims.wall_height_m: expected a positive"),
    "material": (lambda d: _first(d, "car")["material"].update(paint="gold"), r"material.paint: unknown material"),
    "holdout": (lambda d: d["quadrants"]["NW"].update(split="train"), "quadrants.NW.split"),
    "no_objects": (lambda d: d.pop("objects"), "objects: missing"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_world_json(world_copy, case, capsys):
    edit, match = CASES[case]
    if case == "truncated":
        text = (world_copy / "world.json").read_text()
        (world_copy / "world.json").write_text(text[: len(text) // 2])
    else:
        _edit(world_copy, edit)
    with pytest.raises(WorldSpecError, match=match) as e:
        validate_world_dir(world_copy)
    assert "world.json" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(WorldSpecError):
        load_world(world_copy)
    assert main(["world", "validate", str(world_copy)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "world.json" in err[0]


def test_missing_mesh_is_named(world_copy, capsys):
    mesh = sorted((world_copy / "meshes").iterdir())[0]
    mesh.unlink()
    with pytest.raises(WorldSpecError, match=rf"render_meshes\[\d+\].file: .*{mesh.name} is missing"):
        validate_world_dir(world_copy)
    assert main(["world", "validate", str(world_copy)]) == 2


def test_edited_mesh_fails_the_checksum(world_copy):
    mesh = sorted((world_copy / "meshes").iterdir())[0]
    mesh.write_text(mesh.read_text() + "v 0 0 0\n")
    validate_world_dir(world_copy)  # the fast check used on load only checks presence
    with pytest.raises(WorldSpecError, match="does not match its checksum"):
        validate_world_dir(world_copy, check_hashes=True)


def test_missing_folder_and_file(tmp_path, capsys):
    with pytest.raises(WorldSpecError, match="no such directory"):
        validate_world_dir(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(WorldSpecError, match="world.json: missing"):
        validate_world_dir(tmp_path / "empty")
    assert main(["world", "generate", "--preset", "galaxy"]) == 2
    assert "unknown preset 'galaxy'" in capsys.readouterr().err


def test_generate_refuses_to_overwrite_another_world(tiny_world, tmp_path, capsys):
    dst = tmp_path / "w"
    shutil.copytree(tiny_world, dst)
    assert main(["world", "generate", "--preset", "tiny", "--seed", "7", "--out", str(dst), "--quiet"]) == 0
    assert "already there" in capsys.readouterr().out
    assert main(["world", "generate", "--preset", "tiny", "--seed", "8", "--out", str(dst), "--quiet"]) == 2
    assert "pass --force" in capsys.readouterr().err
    assert json.loads((dst / "world.json").read_text())["seed"] == 7  # nothing lost
