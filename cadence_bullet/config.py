"""Presets (``tiny``, ``quick``, ``paper``) as typed, frozen dataclasses, and YAML overrides.

Every number a stage uses lives here, with its unit in the field name. A preset is a
:class:`Preset` holding one section per stage; ``load_config(preset, yaml_path)`` applies a YAML
file of overrides, nested by section, e.g.::

    world:
      size_m: 96
    camera:
      width_px: 128
      height_px: 72

Unknown keys are an error that names the key.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

from cadence_bullet.errors import ConfigError

DepthKind = Literal["planar", "perspective"]
Renderer = Literal["tiny", "egl"]
SplitMode = Literal["random", "quadrant"]
YawMode = Literal["continuous", "headings"]
Algorithm = Literal["double_dqn", "dqn"]
Expert = Literal["planner", "seen_map", "route"]
EXPERTS = get_args(Expert)
"""Who can demonstrate and label the warm start (``warm_start.expert``)."""
Split = Literal["train", "val", "test"]
SPLITS = get_args(Split)
"""The splits of a data set's images and of a world's path sets, in their stored order."""
Mode = Literal["adaptive", "static", "ground_truth"]
MODES = get_args(Mode)
"""What a policy sees and chooses: widths and motion, motion at one width, ground-truth depth."""
Backend = Literal["cache", "live"]
BACKENDS = get_args(Backend)
"""Where the env's observations come from: the observation cache, or PyBullet and the network live."""
MapOccupancy = Literal["sticky", "evidence"]
ValidationSelect = Literal["success", "return", "by_mode"]

DepthEncoding = Literal["linear", "inverse"]
DEPTH_ENCODINGS = get_args(DepthEncoding)


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


@dataclass(frozen=True)
class WorldConfig:
    """The procedural neighbourhood."""

    size_m: float = 160.0
    """Side of the square map, metres; the map spans [-size_m/2, size_m/2) in x and y."""
    grid_res_m: float = 2.0
    """Cell size of the flight-plane occupancy grid, metres."""
    flight_alt_m: float = 4.0
    """Altitude of the flight plane above the ground, metres."""
    safety_margin_m: float = 0.5
    """Horizontal clearance added around obstacles in the flight grid, metres."""
    vertical_margin_m: float = 0.5
    """Half-height of the slab around flight_alt_m in which geometry is an obstacle, metres."""
    street_width_min_m: float = 8.0
    """Narrowest street (kerb to kerb plus sidewalks), metres."""
    street_width_max_m: float = 12.0
    """Widest street, metres."""
    block_min_m: float = 26.0
    """Shortest side of a city block between streets, metres."""
    block_max_m: float = 50.0
    """Longest side of a city block between streets, metres."""
    park_fraction: float = 0.12
    """Probability that a block is a park (trees, open lawn) instead of houses."""
    field_fraction: float = 0.06
    """Probability that a block is an open field (a few trees)."""
    tile_m: float = 64.0
    """Side of the square tiles that visual meshes are merged into, metres."""
    texture_px: int = 256
    """Side of each procedural texture image, pixels."""

    def __post_init__(self) -> None:
        _check(self.size_m > 0, f"world.size_m must be > 0, got {self.size_m}")
        _check(self.grid_res_m > 0, f"world.grid_res_m must be > 0, got {self.grid_res_m}")
        n = self.size_m / self.grid_res_m
        _check(abs(n - round(n)) < 1e-9,
               f"world.size_m {self.size_m} must be a multiple of grid_res_m {self.grid_res_m}")
        _check(self.flight_alt_m > 0, f"world.flight_alt_m must be > 0, got {self.flight_alt_m}")
        _check(self.safety_margin_m >= 0, "world.safety_margin_m must be >= 0")
        _check(self.vertical_margin_m >= 0, "world.vertical_margin_m must be >= 0")
        _check(0 < self.street_width_min_m <= self.street_width_max_m,
               "world.street_width_min_m must be in (0, street_width_max_m]")
        _check(0 < self.block_min_m <= self.block_max_m, "world.block_min_m must be in (0, block_max_m]")
        _check(0 <= self.park_fraction + self.field_fraction < 1,
               "world.park_fraction + field_fraction must be in [0, 1)")
        _check(self.tile_m > 0, "world.tile_m must be > 0")
        _check(16 <= self.texture_px <= 2048, "world.texture_px must be in [16, 2048]")

    @property
    def grid_cells(self) -> int:
        """Cells per side of the flight grid."""
        return int(round(self.size_m / self.grid_res_m))


@dataclass(frozen=True)
class CameraConfig:
    """The forward-looking RGB + depth camera (AirSim's defaults: 256x144, 90 degrees)."""

    width_px: int = 256
    """Image width, pixels."""
    height_px: int = 144
    """Image height, pixels."""
    hfov_deg: float = 90.0
    """Horizontal field of view, degrees."""
    pitch_deg: float = 0.0
    """Camera pitch relative to the body, degrees, positive looks up."""
    min_range_m: float = 1.0
    """Depth values below this are clipped to it, metres."""
    max_range_m: float = 255.0
    """Depth values above this (and the sky) are set to it, metres."""
    near_m: float = 0.1
    """Near clipping plane of the renderer, metres."""
    depth_kind: DepthKind = "perspective"
    """'perspective': metres along the pixel ray (AirSim DepthPerspective); 'planar': along the axis."""
    renderer: Renderer = "tiny"
    """'tiny' (TinyRenderer, CPU, default) or 'egl' (the EGL plugin, opt-in for GPU machines)."""
    shadows: bool = False
    """Cast shadows (costs 2-2.6x render time with TinyRenderer)."""

    def __post_init__(self) -> None:
        _check(8 <= self.width_px <= 4096, f"camera.width_px must be in [8, 4096], got {self.width_px}")
        _check(8 <= self.height_px <= 4096, f"camera.height_px must be in [8, 4096], got {self.height_px}")
        _check(1 <= self.hfov_deg <= 170, f"camera.hfov_deg must be in [1, 170], got {self.hfov_deg}")
        _check(-89 <= self.pitch_deg <= 89, f"camera.pitch_deg must be in [-89, 89], got {self.pitch_deg}")
        _check(0 < self.near_m < self.min_range_m < self.max_range_m,
               "camera ranges must satisfy 0 < near_m < min_range_m < max_range_m")
        _check(self.depth_kind in ("planar", "perspective"),
               f"camera.depth_kind must be 'planar' or 'perspective', got {self.depth_kind!r}")
        _check(self.renderer in ("tiny", "egl"), f"camera.renderer must be 'tiny' or 'egl', got {self.renderer!r}")


@dataclass(frozen=True)
class DroneConfig:
    """The kinematic drone, its discrete actions and its sensors."""

    move_magnitudes_m: tuple[float, ...] = (2.0, 4.0, 8.0, 16.0, 32.0)
    """Magnitudes of strafe-right, strafe-left and forward moves, metres (multiples of the grid)."""
    collision_threshold_m: float = 1.5
    """A step is refused when it would end closer than this to a surface ahead, metres. At
    grid_res_m / 2 + safety_margin_m the sensor refuses what the occupancy grid refuses; a step also
    needs a free next cell in the grid (``KinematicDrone.free_steps``), which covers the thin things
    the rays' sampling could miss, so no margin beyond the grid's is needed."""
    body_half_width_m: float = 1.5
    """Half the width swept by the distance sensor's ray bundle, metres (same rule as above)."""
    range_max_m: float = 10.0
    """Maximum range of the distance sensor, metres."""
    gps_noise_std_m: float = 0.0
    """Standard deviation of the Gaussian noise on the reported x, y, z, metres."""
    yaw_noise_std_deg: float = 0.0
    """Standard deviation of the Gaussian noise on the reported yaw, degrees."""

    def __post_init__(self) -> None:
        _check(len(self.move_magnitudes_m) > 0, "drone.move_magnitudes_m must not be empty")
        _check(all(m > 0 for m in self.move_magnitudes_m), "drone.move_magnitudes_m must be > 0")
        _check(self.collision_threshold_m >= 0, "drone.collision_threshold_m must be >= 0")
        _check(self.range_max_m > 0, "drone.range_max_m must be > 0")
        _check(self.body_half_width_m >= 0, "drone.body_half_width_m must be >= 0")
        _check(self.gps_noise_std_m >= 0 and self.yaw_noise_std_deg >= 0, "drone noise std must be >= 0")


@dataclass(frozen=True)
class CollectConfig:
    """RGB-D data collection."""

    n_samples: int = 20000
    """Number of RGB-depth pairs to collect."""
    shard_size: int = 500
    """Samples per shard file."""
    split_mode: SplitMode = "random"
    """'random': split by the fractions below; 'quadrant': train quadrants vs the hold-out quadrant."""
    train_fraction: float = 0.4
    """Fraction of samples in the train split (random mode)."""
    val_fraction: float = 0.1
    """Fraction of samples in the validation split (random mode); the rest is test."""
    yaw_mode: YawMode = "continuous"
    """'continuous': yaw uniform in [0, 360); 'headings': one of 0, 90, 180, 270 degrees."""
    alt_jitter_m: float = 0.5
    """Altitude jitter around the flight altitude, metres (uniform, +-)."""
    pitch_jitter_deg: float = 5.0
    """Camera pitch jitter, degrees (uniform, +-)."""
    workers: int = 1
    """Parallel render processes."""

    def __post_init__(self) -> None:
        _check(self.n_samples > 0, f"collect.n_samples must be > 0, got {self.n_samples}")
        _check(self.shard_size > 0, f"collect.shard_size must be > 0, got {self.shard_size}")
        _check(self.split_mode in ("random", "quadrant"), "collect.split_mode must be 'random' or 'quadrant'")
        _check(self.yaw_mode in ("continuous", "headings"), "collect.yaw_mode must be 'continuous' or 'headings'")
        _check(0 < self.train_fraction and 0 <= self.val_fraction and self.train_fraction + self.val_fraction <= 1,
               "collect fractions must satisfy 0 < train, 0 <= val, train + val <= 1")
        _check(self.alt_jitter_m >= 0 and self.pitch_jitter_deg >= 0, "collect jitters must be >= 0")
        _check(self.workers >= 1, f"collect.workers must be >= 1, got {self.workers}")


@dataclass(frozen=True)
class PathsConfig:
    """A* episode sets and the curriculum's difficulty levels."""

    goal_radius_m: float = 4.0
    """The goal is reached within this 2D distance of the target, metres."""
    n_train: int = 20000
    """Training paths (in the three training quadrants)."""
    n_val: int = 1000
    """Validation paths (in the hold-out quadrant)."""
    n_test: int = 1000
    """Test paths (in the hold-out quadrant, disjoint from validation)."""
    level_edges: tuple[int, ...] = (4, 5, 6, 7, 8, 9, 10, 11, 12, 13)
    """Upper path lengths (actions) of every level but the last: <=4, 5, ..., 13, >=14 (11 levels)."""
    max_starts: int = 200000
    """Give up sampling a split after this many start states."""

    def __post_init__(self) -> None:
        _check(self.goal_radius_m > 0, "paths.goal_radius_m must be > 0")
        _check(self.n_train >= 0 and self.n_val >= 0 and self.n_test >= 0, "paths counts must be >= 0")
        _check(len(self.level_edges) >= 1 and list(self.level_edges) == sorted(set(self.level_edges)),
               "paths.level_edges must be increasing")
        _check(self.max_starts > 0, "paths.max_starts must be > 0")

    @property
    def n_levels(self) -> int:
        return len(self.level_edges) + 1


@dataclass(frozen=True)
class CacheConfig:
    """The observation cache."""

    chunk_cells: int = 16
    """Side of the square spatial chunks the cache is built in, cells."""
    workers: int = 1
    """Parallel render processes."""

    def __post_init__(self) -> None:
        _check(self.chunk_cells >= 1, "cache.chunk_cells must be >= 1")
        _check(self.workers >= 1, "cache.workers must be >= 1")


DEPTH_LOSSES = ("l1", "log_l1", "inv_l1", "rel_l1")
"""The depth network's per-pixel losses (perception.train.depth_loss)."""
WIDTH_SAMPLING = ("all", "sandwich")
"""Which widths a training step trains (perception.train.step_widths)."""
MEMORY_FORMATS = ("auto", "channels_last", "contiguous")
"""Tensor layouts for training the depth network (perception.train.memory_format)."""
DEPTH_ACTIVATIONS = ("auto", "relu", "selu")
"""The depth network's activations after every hidden layer's norm (perception.network.ACTIVATIONS;
``auto``: perception.network.resolve_activation)."""


@dataclass(frozen=True)
class MDEConfig:
    """Training the slimmable depth network."""

    alpha: int = 64
    """Static width constant: the widest hidden layers have alpha channels."""
    rhos: tuple[float, ...] = (1.0, 0.5, 0.25, 0.125)
    """Widths trained together (configuration I); every step sums the loss over all of them."""
    epochs: int = 10
    """Maximum training epochs (quick: 10 epochs of the 8,000 training images fit 20 minutes on 2 cores)."""
    batch_size: int = 16
    """Images per optimizer step. In a short budget more steps beat larger batches: 3 epochs of 3,000
    images at batch 32 / 16 reached AbsRel 0.248 / 0.229 at rho 1, with the gradient term batch
    32 / 16 / 8 0.220 / 0.186 / 0.172; in an equal time batch 16 and 8 tie (0.176 / 0.172)."""
    lr: float = 1e-2
    """Peak learning rate (AdamW, cosine decay over the epochs)."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    patience: int = 10
    """Stop after this many epochs without a better validation loss (quick: never; the cosine schedule
    runs its course, and a noisy narrow width once stopped a run at epoch 6 of 11)."""
    loss: str = "log_l1"
    """Per-pixel loss: ``l1`` on depth / max_depth (the paper's), ``log_l1`` on log depth, ``inv_l1`` on inverse
    depth or ``rel_l1``, the AbsRel itself (the last three weigh near range; perception.train.depth_loss)."""
    augment: bool = False
    """Random horizontal flips and brightness/contrast/colour jitter of the training images (the
    network underfits its budget and the test images are rendered as the training ones: off for
    quick, rho 1 AbsRel 0.186 -> 0.180 in the short budget; the paper preset keeps them)."""
    grad_weight: float = 0.5
    """Weight of the gradient-matching term on log depth beside ``loss`` (0: off, the paper's;
    perception.train.gradient_loss): sharp depth edges where the truth has them."""
    min_channels: int = 4
    """Every hidden layer keeps at least this many channels at any width (1: the paper's ceil(rho * C), which at
    alpha 64 and rho 1/8 leaves one channel at full resolution). A floored width does more work than a static
    network of size alpha * rho and is priced at the static size of equal multiply-accumulates
    (perception.network.priced_size)."""
    deep_min_channels: int = 8
    """A second channel floor for the hidden layers at 1/4, 1/8 and 1/16 resolution, where a channel costs 1/16
    to 1/256 of one at full resolution (0: ``min_channels`` there too, the paper's): the narrow widths' capacity
    where it is cheap."""
    activation: str = "auto"
    """Activation after every hidden layer's batch norm: ``selu`` (DGNLNet's, the paper's), ``relu``, or
    ``auto``: ReLU where every hidden layer keeps at least 4 channels at every width, SELU where one is narrower
    (perception.network.resolve_activation; a ReLU layer of one or two channels dies)."""
    image_skip: bool = True
    """The head also convolves the image at full resolution, a 3x3 convolution 3 -> alpha / 8 added before its
    norm (DGNLNet's first layer halves the resolution, so its head sees full-resolution detail only through the
    decoder). Adds 27 multiply-accumulates per pixel and active head channel, priced by
    perception.network.priced_size."""
    encoder_residuals: int = 1
    """Residual 3x3 blocks x + act(bn(conv(x))) after each encoder stage at 1/4, 1/8 and 1/16 resolution
    (perception.network.RESIDUAL_STAGES; 0: DGNLNet's encoder, one convolution a stage, the paper's). Priced by
    perception.network.priced_size."""
    signed_head: bool = True
    """The depth output reads the head's normalised features with both signs, relu(x) and relu(-x), each by its
    own 1x1 weights, in place of the activation and one 1x1 convolution (False: DGNLNet's, the paper's): with
    one sign a narrow width whose few output weights share a sign can only move its depth one way from the bias.
    Adds one multiply-accumulate per pixel and active head channel."""
    distill: bool = False
    """In-place distillation: narrower widths also learn from the full width's prediction."""
    width_sampling: str = "all"
    """Which widths each optimizer step trains: ``all`` of ``rhos``, or ``sandwich`` (the largest, the
    smallest and one other drawn at random: the sandwich rule of universally slimmable networks)."""
    full_width_share: float = 0.0
    """Share of ``epochs`` that train the widest width alone before every width trains (the progressive
    shrinking of once-for-all networks; 0: every width from the start). Rounded down, and at least one epoch is
    left for every width (:meth:`full_width_epochs`); a widest-only epoch costs 0.35-0.45x an all-widths one."""
    full_width_loss_weight: float = 1.0
    """The widest width's loss counts this many times in each step's sum over the widths (1: every width alike);
    unlike ``full_width_share`` every width still trains on every step."""
    bn_calibration_images: int = 1024
    """Before each validation, recompute every width's batch-norm statistics over this many
    training images (0: keep the running averages; perception.slim.calibrate_batch_norm). At rho
    1/8 the running averages lagged the weights: validation AbsRel 1.82, calibrated on 512 images 0.30."""
    memory_format: str = "auto"
    """Tensor layout for training: ``channels_last`` (oneDNN's convolutions, faster with AVX-512),
    ``contiguous`` (batch norm of few channels at full resolution is cheaper, faster on AVX2), or ``auto``:
    channels-last where the CPU has AVX-512, else contiguous (``python -m cadence_bullet.bench network`` measures
    both)."""
    max_train_images: int = 0
    """Train on at most this many images per epoch (0: all of the train split)."""
    val_images: int = 500
    """Validate every epoch on this many images of the val split, the same ones each time (0: all).
    Quick's 2,000 took 8.8 s of a 105 s epoch at four widths; 500 pay for the image skip's time."""
    max_depth_m: float = 255.0
    """Depth at the sigmoid's upper end, metres."""

    def __post_init__(self) -> None:
        _check(self.alpha >= 8 and self.alpha % 8 == 0, f"mde.alpha must be a multiple of 8, got {self.alpha}")
        _check(len(self.rhos) > 0 and all(0 < r <= 1 for r in self.rhos), "mde.rhos must be in (0, 1]")
        _check(self.epochs >= 1 and self.batch_size >= 1 and self.patience >= 1, "mde epochs, batch, patience >= 1")
        _check(self.grad_weight >= 0, f"mde.grad_weight must be >= 0, got {self.grad_weight}")
        _check(self.min_channels >= 1, f"mde.min_channels must be >= 1, got {self.min_channels}")
        _check(self.deep_min_channels >= 0, f"mde.deep_min_channels must be >= 0, got {self.deep_min_channels}")
        _check(0 <= self.full_width_share < 1, f"mde.full_width_share must be in [0, 1), got {self.full_width_share}")
        _check(self.full_width_loss_weight > 0,
               f"mde.full_width_loss_weight must be > 0, got {self.full_width_loss_weight}")
        _check(self.encoder_residuals >= 0, f"mde.encoder_residuals must be >= 0, got {self.encoder_residuals}")
        counts = (self.max_train_images, self.bn_calibration_images, self.val_images)
        _check(self.lr > 0 and self.weight_decay >= 0 and min(counts) >= 0,
               "mde lr > 0, decay >= 0, image counts >= 0")
        _check(self.loss in DEPTH_LOSSES, f"mde.loss must be one of {', '.join(DEPTH_LOSSES)}, got {self.loss!r}")
        _check(self.activation in DEPTH_ACTIVATIONS,
               f"mde.activation must be one of {', '.join(DEPTH_ACTIVATIONS)}, got {self.activation!r}")
        _check(self.memory_format in MEMORY_FORMATS,
               f"mde.memory_format must be one of {', '.join(MEMORY_FORMATS)}, got {self.memory_format!r}")
        _check(self.width_sampling in WIDTH_SAMPLING,
               f"mde.width_sampling must be one of {', '.join(WIDTH_SAMPLING)}, got {self.width_sampling!r}")

    def full_width_epochs(self) -> int:
        """How many of the first epochs train the widest width alone (``full_width_share``)."""
        return min(math.floor(self.full_width_share * self.epochs + 1e-9), self.epochs - 1)


@dataclass(frozen=True)
class EnergyConfig:
    """Which energy profile prices a forward pass of the depth network (the reward's E(rho))."""

    profile: str = "jetson-orin-nano"
    """A shipped profile's name, a name under models/energy, or a path to a profile JSON."""


@dataclass(frozen=True)
class NavConfig:
    """The navigation-and-adaptation environment."""

    tau: int = 3
    """Depth maps and pose vectors kept in the observation FIFO, newest first."""
    policy_height_px: int = 36
    """Height of the depth maps the policy sees (downsampled from the camera's), pixels."""
    policy_width_px: int = 64
    """Width of the depth maps the policy sees, pixels."""
    rhos: tuple[float, ...] = (1.0, 0.5, 0.25, 0.125, 0.0)
    """Widths the adaptive policy chooses from (0: skip the camera and the network)."""
    initial_rho: float = 1.0
    """Width used for the first observation of an episode."""
    time_limit_factor_train: float = 4.0
    """Episode limit = ceil(factor x A* length) steps, in training."""
    time_limit_factor_eval: float = 8.0
    """The same in evaluation."""
    goal_reward: float = 40.0
    """Reward at the goal."""
    timeout_penalty: float = 10.0
    """Penalty when the time limit is hit."""
    step_penalty: float = 1.0
    """Penalty every step."""
    distance_scale_per_m: float = 0.01
    """Weight of the distance to the target in the step reward, per metre (paper: 1)."""
    energy_scale_per_mj: float = 0.004
    """Weight of the depth network's energy in the step reward, per millijoule (paper: 1). At alpha 64 under the
    Jetson profile rho 1 (196 mJ) costs 0.79 reward a step at 0.004, against the step penalty's 1."""
    egocentric_bearing: bool = True
    """Bearing to the target relative to the heading (True) or in the world frame (the paper)."""
    absolute_pose_in_vec: bool = True
    """Keep in each step's vector the distance to the map's edge ahead and the heading (the
    paper's); without them the vector holds the target's distance and bearing and what the
    avoidance measured, nothing that says where on the map the drone is."""
    range_in_vec: bool = True
    """Add to each step's vector the free distance forward, right and left that the drone's
    avoidance measures (metres, up to the longest move), so that the policy knows which moves the
    avoidance would stop; the paper's vector has none (off on the paper preset)."""
    last_move_in_vec: bool = True
    """Add to each step's vector whether the avoidance stopped the last move and the share of its
    magnitude it went (a blocked move otherwise leaves the observation unchanged; off on the paper
    preset)."""

    map_in_obs: bool = False
    """Add the map the flight builds from the depth it perceives to the observation (``map``: two
    egocentric crops, ``nav.perceived_map``); off on the paper preset, whose observation is the
    paper's."""
    map_cells: int = 32
    """Side of each of the map's two crops, cells (even): the fine one at the grid's resolution, the
    coarse one twice its extent."""
    map_range_m: float = 64.0
    """Depth beyond this maps nothing past it, metres."""
    map_visits: bool = True
    """The map's crops hold the visit count of each cell (0, 1, 2, 3 or more)."""
    mask_blocked_moves: bool = False
    """Add ``movable`` to the observation (which motions the avoidance's free distance lets move the
    drone at all), and let the policy choose only among those (rotations always move it)."""
    map_bumps: bool = True
    """A move the avoidance stopped short marks the cell it could not enter occupied (what the
    distance sensor measured), so that the map learns the obstacles the depth maps missed."""
    map_range_sensor: bool = False
    """Each step the map also takes what the avoidance's distance sensor measures (the ranges of
    ``nav.range_in_vec``): in each move direction, the first cell its free distance ends before
    (within the longest move) is occupied for good, as a bump's is, so that a move the sensor
    knows is blocked is blocked on the map and in its route too."""
    map_range_free: bool = False
    """With ``nav.map_range_sensor``, the cells the sensor measures free in each move direction
    (within the longest move) are also free for good: no frame's depth can mark them occupied, so
    that an estimate's phantom obstacle in the drone's own lines of motion is erased where the
    sensor has looked."""
    map_occupancy: MapOccupancy = "sticky"
    """How the map combines frames (``nav.perceived_map.OCCUPANCY_RULES``): 'sticky', a cell hit
    once stays occupied; 'evidence', a cell is occupied while the frames that hit it outnumber
    those whose rays passed it (for the network's estimates, whose errors put obstacles in open
    space)."""

    map_plan_in_obs: bool = False
    """Add ``plan`` to the observation (with ``nav.map_in_obs``): which motions start the shortest
    route to the goal on the optimistic perceived map (``nav.map_planner.PerceivedRoute``), a
    planner's hint that reads only what the drone perceived."""

    shaping_per_action: float = 0.0
    """Potential-based shaping in training episodes: Phi = -this x the planner's actions to the goal,
    the reward gains gamma Phi(s') - Phi(s) (Ng et al. 1999; the optimal policy is unchanged, the
    credit for a step towards the goal comes at once; 0: off)."""
    world_seeds: tuple[int, ...] = ()
    """The worlds a policy trains on when ``cadence train`` is given no ``--world``: worlds/PRESET-SEED
    for each seed, with their caches and path sets at the default folders (episodes from every
    world's training quadrants, validation and test on every hold-out quadrant); empty: ``--world``
    is required."""

    @property
    def vec_per_step(self) -> int:
        """Values of the pose vector per step: 4 (2 without the absolute pose), plus 3 for the ranges,
        plus 2 for the last move."""
        return 2 + 2 * self.absolute_pose_in_vec + 3 * self.range_in_vec + 2 * self.last_move_in_vec

    def __post_init__(self) -> None:
        _check(self.tau >= 1, "nav.tau must be >= 1")
        _check(self.policy_height_px >= 8 and self.policy_width_px >= 8, "nav policy resolution >= 8 px")
        _check(len(self.rhos) > 0 and all(0 <= r <= 1 for r in self.rhos), "nav.rhos must be in [0, 1]")
        _check(self.initial_rho in self.rhos, f"nav.initial_rho {self.initial_rho} is not one of nav.rhos")
        _check(self.time_limit_factor_train > 0 and self.time_limit_factor_eval > 0, "nav time limits > 0")
        _check(self.shaping_per_action >= 0, "nav.shaping_per_action must be >= 0")
        _check(8 <= self.map_cells <= 128 and self.map_cells % 2 == 0,
               f"nav.map_cells must be even and in [8, 128], got {self.map_cells}")
        _check(0 < self.map_range_m <= 255, f"nav.map_range_m must be in (0, 255] metres, got {self.map_range_m}")
        _check(self.map_occupancy in get_args(MapOccupancy),
               f"nav.map_occupancy {self.map_occupancy!r} is not sticky or evidence")
        _check(self.map_in_obs or not self.map_plan_in_obs,
               "nav.map_plan_in_obs needs nav.map_in_obs (the route is planned on the perceived map)")
        _check(self.map_in_obs or not self.map_range_sensor,
               "nav.map_range_sensor needs nav.map_in_obs (it writes the sensor's readings on the perceived map)")
        _check(self.map_range_sensor or not self.map_range_free,
               "nav.map_range_free needs nav.map_range_sensor (it writes the free part of the sensor's readings)")
        _check(all(int(s) == s and s >= 0 for s in self.world_seeds) and len(set(self.world_seeds)) == len(
            self.world_seeds), f"nav.world_seeds must be distinct seeds >= 0, got {list(self.world_seeds)}")


@dataclass(frozen=True)
class DQNConfig:
    """The off-policy algorithm: its updates, exploration and network."""

    algorithm: Algorithm = "double_dqn"
    """'double_dqn' (the paper's; with DQfD's demonstrations where the ``dqfd`` section asks for
    them) or 'dqn' (stable-baselines3's DQN, max target, no DQfD)."""
    total_timesteps: int = 300000
    """Environment steps to train for (quick, with the map and its route: 100,000 steps, gradient
    steps included, in about 8 minutes on 2 cores)."""
    learning_rate: float = 3e-4
    """Adam learning rate (for batch 256; 1e-4 was the rate of batch 32, scaled by the square root
    of the batch ratio)."""
    gamma: float = 0.95
    """Discount factor (the reference release: 0.99)."""
    buffer_size: int = 100000
    """Replay buffer transitions."""
    n_envs: int = 16
    """Envs stepped side by side (one process, SB3's DummyVecEnv: the cached env is cheap, the
    per-step overhead is the policy's forward pass, which is batched over the envs)."""
    batch_size: int = 256
    """Transitions per gradient step."""
    learning_starts: int = 1000
    """Steps of random actions before learning."""
    train_freq: int = 4
    """Steps of every env between rounds of gradient steps (a round follows train_freq x n_envs
    transitions)."""
    gradient_steps: int = 1
    """Gradient steps per round; ``replay_ratio`` gives the transitions sampled per transition."""
    target_update_interval: int = 2000
    """Transitions between target-network updates."""
    n_steps: int = 1
    """n-step returns of the replayed transitions (``nav.replay.DictNStepReplayBuffer``; 1: the
    one-step TD target). DQfD's demonstrations keep one-step targets."""
    exploration_steps: int = 30000
    """Steps over which epsilon falls from 1 to exploration_final_eps."""
    exploration_initial_eps: float = 0.2
    """Epsilon at the first step (the paper: 1; lower for a warm-started Q-network)."""
    exploration_final_eps: float = 0.05
    """Final epsilon."""
    net_arch: tuple[int, ...] = (128, 128, 128)
    """Hidden layers of the Q head after the features extractor."""
    cnn_channels: tuple[int, int, int] = (16, 32, 64)
    """Filters of the three conv layers of the features extractor (NatureCNN's: 32, 64, 64). Half
    of NatureCNN's in the first two layers trains about 1.7x faster on 36 x 64 maps; the last
    layer's 64 keep the 256 features NatureCNN's flatten gives (16-32-32 lost 4-8 points of warm
    start test success)."""
    cnn_features: int = 256
    """Width of the linear layer after the conv layers."""
    map_cnn_channels: tuple[int, int, int] = (8, 16, 16)
    """Filters of the three conv layers over the map's crops (``nav.map_in_obs``): 4 x 4 stride 2,
    4 x 4 stride 2, 3 x 3 stride 1 (16-32-32 with 256 features costs 2.9x a step's time without
    the map, this 1.6x)."""
    map_features: int = 128
    """Width of the linear layer after the map's conv layers."""
    q_head: Literal["joint", "factorised"] = "factorised"
    """The Q head after the hidden layers: one output per (motion, width) pair (joint, the paper's) or a state
    value plus a motion advantage plus a width advantage (factorised, ``nav.dqn.FactorisedQHead``: the warm
    start's classifier then trains the motions alone and the widths are learned by TD from the energy term; a
    dueling head where there is one width)."""
    depth_encoding: DepthEncoding = "linear"
    """What the CNN sees of the depth maps: metres / 255 (linear) or 1 / metres (inverse)."""
    checkpoint_steps: int = 50000
    """Steps between resumable checkpoints (model, replay buffer, curriculum, counters); the quick
    preset's full buffer (100,000 transitions of 3 x 36 x 64 depth maps) is 1.4 GB on disk."""

    def __post_init__(self) -> None:
        _check(min(self.total_timesteps, self.batch_size, self.buffer_size, self.n_envs, self.train_freq, self.n_steps,
                   self.gradient_steps, self.cnn_features, *self.cnn_channels, self.map_features,
                   *self.map_cnn_channels) > 0, "dqn sizes must be > 0")
        _check(0 < self.gamma <= 1, "dqn.gamma must be in (0, 1]")
        _check(self.algorithm in ("double_dqn", "dqn"), f"dqn.algorithm {self.algorithm!r} is not double_dqn or dqn")
        _check(self.q_head in ("joint", "factorised"), f"dqn.q_head {self.q_head!r} is not joint or factorised")
        _check(0 <= self.exploration_final_eps <= self.exploration_initial_eps <= 1,
               "dqn: 0 <= exploration_final_eps <= exploration_initial_eps <= 1")

    @property
    def replay_ratio(self) -> float:
        """Transitions sampled for gradient steps per environment transition: 4 with the quick
        defaults (16 envs, batch 256 every 4 steps of each); 8 for one env with batch 32 every 4
        steps (the set-up before, and the paper preset's)."""
        return self.batch_size * self.gradient_steps / (self.train_freq * self.n_envs)


@dataclass(frozen=True)
class CurriculumConfig:
    """The training curriculum over the difficulty levels (one owner: the trainer's sampler)."""

    burn_in_episodes: int = 0
    """Episodes on the first level."""
    level_up_episodes: int = 1
    """Episodes between level-ups (fixed schedule)."""
    level_up_success: float = 0.0
    """Level up when the current level's training success reaches this (0: fixed schedule)."""
    level_up_window: int = 200
    """Episodes of the current level the success-gated schedule averages over."""

    def __post_init__(self) -> None:
        _check(0 <= self.level_up_success <= 1, "curriculum.level_up_success must be in [0, 1]")
        _check(self.burn_in_episodes >= 0 and self.level_up_episodes >= 0 and self.level_up_window > 0,
               "curriculum episode counts must be >= 0 (window > 0)")


@dataclass(frozen=True)
class ValidationConfig:
    """Validation during training: the best model and early stopping."""

    val_every_episodes: int = 1000
    """Validation period, training episodes."""
    val_paths: int = 200
    """Validation paths evaluated each time."""
    patience: int = 8
    """Validations without improvement before stopping."""
    select: ValidationSelect = "return"
    """What the best model maximises on the validation paths: the success rate (the paper's
    accuracy), or the mean return, the RL's own objective, which also prices the widths' energy
    (success alone kept an adaptive warm start whose untrained widths all tie at rho 1); 'by_mode':
    the success rate where the width is fixed (ground truth, static), the return where the policy
    chooses it (adaptive), :func:`validation_select`."""

    def __post_init__(self) -> None:
        _check(self.val_every_episodes > 0 and self.val_paths > 0 and self.patience > 0,
               "validation counts must be > 0")
        _check(self.select in get_args(ValidationSelect),
               f"validation.select {self.select!r} is not success, return or by_mode")


def validation_select(select: str, mode: str) -> str:
    """What ``validation.select`` maximises for a policy of ``mode``: 'success' or 'return'."""
    if select != "by_mode":
        return select
    return "return" if mode == "adaptive" else "success"


@dataclass(frozen=True)
class WarmStartConfig:
    """The warm start before RL: A* demonstrations, the classifier and DAgger."""

    demo_paths: int = 6000
    """A* train paths replayed as demonstrations for pre-training (0: no warm start)."""
    demo_all_optimal: bool = True
    """Count every optimal motion of a demonstration state as expert (else only A*'s)."""
    expert: Expert = "planner"
    """Who demonstrates and labels DAgger's states: 'planner' (A* on the whole map) or 'seen_map'
    (the planner on the map as far as the drone has seen it, unseen cells free, replanned as it
    sees more: ``data.seen_map``; it flies its own demonstrations, about 2x A*'s length, and
    costs about 15 ms a labelled state on quick), or 'route' (the observation's own route hint,
    ``nav.map_plan_in_obs``: the planner on the perceived map, which knows only what the policy's
    depth showed; it flies its own demonstrations, and its labels are read from the observation)."""
    label_workers: int = 2
    """Processes the seen-map expert flies its demonstrations (one world each) and labels DAgger's
    flights over (the result is the same for any count)."""
    pretrain_epochs: int = 12
    """Epochs of cross-entropy pre-training of the Q-network on the demonstrations."""
    pretrain_learning_rate: float = 5e-4
    """Adam learning rate of the pre-training (the RL's own is dqn.learning_rate)."""
    dagger_rounds: int = 3
    """DAgger rounds after pre-training: fly the classifier on train paths, label the states it
    visits with the planner's optimal motions, pre-train again on everything (0: none)."""
    dagger_paths: int = 2000
    """Train paths flown per DAgger round."""
    dagger_epochs: int = 3
    """Epochs over the aggregated labels after each DAgger round."""
    calibrate_values: bool = False
    """After the classifier, fit the factorised head's state value to the demonstrations' returns
    (``nav.warm_start.calibrate_state_values``; the greedy policy is unchanged), so that RL's first
    TD targets are on the scale of the returns rather than of the classifier's logits."""

    def __post_init__(self) -> None:
        _check(min(self.demo_paths, self.pretrain_epochs, self.dagger_rounds, self.dagger_paths,
                   self.dagger_epochs) >= 0, "warm_start counts must be >= 0")
        _check(self.label_workers >= 1, "warm_start.label_workers must be >= 1")


@dataclass(frozen=True)
class DQfDConfig:
    """DQfD (Hester et al. 2018) over the double DQN, on the warm start's demonstrations."""

    dqfd_pretrain_steps: int = 0
    """Gradient steps of DQfD's pre-training phase (TD + large-margin loss on the demonstrations
    only) after the classifier, so that RL starts from Q-values (0: none)."""
    demo_in_batch: float = 0.25
    """Share of every batch drawn from the permanent demonstration set (0: pre-training only)."""
    demo_margin: float = 0.8
    """Margin of the large-margin loss on demonstration samples."""
    demo_margin_weight: float = 1.0
    """Weight of the large-margin loss."""

    def __post_init__(self) -> None:
        _check(0 <= self.demo_in_batch < 1, "dqfd.demo_in_batch must be in [0, 1)")
        _check(self.dqfd_pretrain_steps >= 0, "dqfd.dqfd_pretrain_steps must be >= 0")

    @property
    def used(self) -> bool:
        return self.demo_in_batch > 0 or self.dqfd_pretrain_steps > 0


POLICY_FAMILIES = ("ground_truth", "static_networks", "slimmable_static", "adaptive_I", "adaptive_II")
"""The paper's policies, by family (``cadence experiment``): the ground-truth-depth policy; the
static pipelines with separately trained static networks of sizes alpha/8 ... alpha; the slimmable
network held at each width of configuration I; the adaptive policies of configurations I and II."""


@dataclass(frozen=True)
class ExperimentConfig:
    """The paper's whole study for a preset (``cadence experiment``, cadence_bullet.experiment)."""

    seeds: tuple[int, ...] = (0, 1, 2)
    """Seeds of every policy (``--seeds`` overrides them)."""
    policies: tuple[str, ...] = POLICY_FAMILIES
    """Which families of :data:`POLICY_FAMILIES` the study trains."""
    rhos_ii: tuple[float, ...] = (1.0, 1 / 32, 1 / 64)
    """Widths of the slimmable configuration II (the paper's: 1, 1/32, 1/64); its adaptive policy
    also chooses 0. At alpha 64 its narrowest layers keep one channel."""
    cpus_per_trial: float = 1.0
    """CPUs Ray reserves for each (policy, seed) trial; torch runs that many threads in it."""
    baseline_paths: int = 1000
    """Test paths (an even spread of every world's) the report flies each baseline on: A*, the
    seen-map expert and the perceived-map planners on the rendered depth and at each width (the
    seen-map expert and the map_plan planner cost about 0.3 s a quick path); 0: all."""

    def __post_init__(self) -> None:
        _check(len(self.seeds) > 0 and all(int(s) == s and s >= 0 for s in self.seeds)
               and len(set(self.seeds)) == len(self.seeds), f"experiment.seeds must be distinct seeds >= 0, "
               f"got {list(self.seeds)}")
        unknown = [p for p in self.policies if p not in POLICY_FAMILIES]
        _check(len(self.policies) > 0 and not unknown,
               f"experiment.policies: unknown {unknown} (known: {', '.join(POLICY_FAMILIES)})")
        _check(len(self.rhos_ii) > 1 and max(self.rhos_ii) == 1 and all(0 < r <= 1 for r in self.rhos_ii),
               "experiment.rhos_ii must include 1 and be in (0, 1]")
        _check(self.cpus_per_trial > 0, "experiment.cpus_per_trial must be > 0")
        _check(self.baseline_paths >= 0, "experiment.baseline_paths must be >= 0 (0: all)")


@dataclass(frozen=True)
class Preset:
    """A whole configuration: one section per stage."""

    name: str = "custom"
    """Preset name, recorded next to every artefact ("custom": the dataclass defaults, which match no
    named preset; :data:`PRESETS` names its own)."""
    seed: int = 7
    """Default seed of every stage (a script's --seed overrides it)."""
    world: WorldConfig = field(default_factory=WorldConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    drone: DroneConfig = field(default_factory=DroneConfig)
    collect: CollectConfig = field(default_factory=CollectConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)
    cache: CacheConfig = field(default_factory=CacheConfig)
    mde: MDEConfig = field(default_factory=MDEConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    nav: NavConfig = field(default_factory=NavConfig)
    dqn: DQNConfig = field(default_factory=DQNConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    validation: ValidationConfig = field(default_factory=ValidationConfig)
    warm_start: WarmStartConfig = field(default_factory=WarmStartConfig)
    dqfd: DQfDConfig = field(default_factory=DQfDConfig)
    experiment: ExperimentConfig = field(default_factory=ExperimentConfig)

    def __post_init__(self) -> None:
        for m in self.drone.move_magnitudes_m:
            steps = m / self.world.grid_res_m
            _check(abs(steps - round(steps)) < 1e-9 and steps >= 1,
                   f"drone.move_magnitudes_m: {m} is not a multiple of world.grid_res_m {self.world.grid_res_m}")

        _check(self.dqn.algorithm == "double_dqn" or not self.dqfd.used,
               "dqn.algorithm 'dqn' has no DQfD: set dqfd.demo_in_batch and dqfd.dqfd_pretrain_steps to 0")
        _check(self.warm_start.expert != "route" or self.nav.map_plan_in_obs,
               "warm_start.expert: route needs nav.map_plan_in_obs (its labels are the observation's plan)")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


PRESETS: dict[str, Preset] = {
    "tiny": Preset(
        name="tiny",
        world=WorldConfig(size_m=48.0, grid_res_m=2.0, block_min_m=18.0, block_max_m=30.0,
                          park_fraction=0.0, field_fraction=0.0, tile_m=48.0, texture_px=64),
        camera=CameraConfig(width_px=64, height_px=36),
        drone=DroneConfig(move_magnitudes_m=(2.0, 4.0, 8.0, 16.0)),
        collect=CollectConfig(n_samples=40, shard_size=16),
        paths=PathsConfig(n_train=300, n_val=40, n_test=40, max_starts=5000),
        cache=CacheConfig(chunk_cells=8),
        mde=MDEConfig(alpha=16, epochs=2, batch_size=8, patience=2),
        nav=NavConfig(policy_height_px=36, policy_width_px=64),
        dqn=DQNConfig(total_timesteps=600, learning_starts=100, buffer_size=2000, target_update_interval=100,
                      exploration_steps=300, net_arch=(32, 32), checkpoint_steps=200),
        curriculum=CurriculumConfig(burn_in_episodes=5, level_up_episodes=5, level_up_success=0.3, level_up_window=5),
        validation=ValidationConfig(val_every_episodes=10, val_paths=5, patience=100),
        warm_start=WarmStartConfig(demo_paths=50, pretrain_epochs=2, dagger_rounds=1, dagger_paths=10, dagger_epochs=1),
        dqfd=DQfDConfig(dqfd_pretrain_steps=50),
        # at alpha 16 the paper's 1/32 and 1/64 are sizes below the energy profile's smallest (1)
        experiment=ExperimentConfig(seeds=(0,), rhos_ii=(1.0, 1 / 8, 1 / 16)),
    ),
    "quick": Preset(
        name="quick",
        world=WorldConfig(size_m=160.0, grid_res_m=2.0),
        camera=CameraConfig(width_px=128, height_px=72),
        drone=DroneConfig(move_magnitudes_m=(2.0, 4.0, 8.0, 16.0, 32.0)),
        collect=CollectConfig(n_samples=20000, shard_size=500),
        # three training worlds: ground truth +7.6 points on quick-7's hold-out paths and +6.5 on an
        # unseen world over one world's policies; with the values calibrated, adaptive RL gains +10.6
        # points over its warm start (3 seeds each, docs/ablations.md)
        # the navigator with memory (docs/ablations.md, map-route.yaml): the perceived map with the
        # route planned on it in the observation, the blocked moves masked, the route as the warm
        # start's teacher; the evidence map, which the network's estimates need
        nav=NavConfig(world_seeds=(7, 9, 10), map_in_obs=True, mask_blocked_moves=True, map_range_sensor=True,
                      map_plan_in_obs=True, map_occupancy="evidence"),
        dqn=DQNConfig(total_timesteps=100_000, learning_rate=1e-4),
        validation=ValidationConfig(val_paths=1000, select="by_mode"),
        warm_start=WarmStartConfig(calibrate_values=True, expert="route", demo_paths=1500, dagger_rounds=2,
                                   dagger_paths=1000),
    ),
    "paper": Preset(
        name="paper",
        world=WorldConfig(size_m=480.0, grid_res_m=1.0, tile_m=80.0),
        camera=CameraConfig(width_px=256, height_px=144),
        drone=DroneConfig(move_magnitudes_m=(1.0, 2.0, 4.0, 8.0, 16.0, 32.0), collision_threshold_m=1.0,
                          body_half_width_m=1.0),
        mde=MDEConfig(alpha=256, epochs=60, batch_size=32, patience=8, loss="l1", lr=2e-3, bn_calibration_images=0,
                      min_channels=1, deep_min_channels=0, grad_weight=0.0, augment=True, activation="selu",
                      image_skip=False, encoder_residuals=0, signed_head=False, val_images=0),
        nav=NavConfig(policy_height_px=144, policy_width_px=256, distance_scale_per_m=1.0, energy_scale_per_mj=1.0,
                      egocentric_bearing=False, range_in_vec=False, last_move_in_vec=False),
        dqn=DQNConfig(total_timesteps=50_000_000, learning_rate=5e-4, gamma=0.99, checkpoint_steps=500000,
                      exploration_initial_eps=1.0, n_envs=1, batch_size=32, target_update_interval=1000,
                      cnn_channels=(32, 64, 64), q_head="joint"),
        curriculum=CurriculumConfig(burn_in_episodes=10000, level_up_episodes=10000, level_up_success=0.0),
        validation=ValidationConfig(val_every_episodes=10000, val_paths=1000, patience=10, select="success"),
        warm_start=WarmStartConfig(demo_paths=0),
        dqfd=DQfDConfig(demo_in_batch=0.0),
        collect=CollectConfig(n_samples=20000, shard_size=500),
    ),
}


def get_preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})") from None


def _coerce(value: Any, typ: Any, where: str) -> Any:
    """Convert a YAML scalar or list to the dataclass field type, or raise ConfigError."""
    origin = typing.get_origin(typ)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        (elem,) = {a for a in typing.get_args(typ) if a is not Ellipsis}
        return tuple(_coerce(v, elem, where) for v in value)
    if origin is Literal:
        if value not in typing.get_args(typ):
            raise ConfigError(f"{where}: expected one of {typing.get_args(typ)}, got {value!r}")
        return value
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    raise AssertionError(f"unsupported config type {typ} at {where}")


def apply_overrides(obj: Any, overrides: Mapping[str, Any], where: str = "") -> Any:
    """Return a copy of the dataclass ``obj`` with nested ``overrides`` applied.

    Raises:
        ConfigError: an unknown key (named with its dotted path) or a value of the wrong type.
    """
    if not isinstance(overrides, Mapping):
        raise ConfigError(f"{where or 'config'}: expected a mapping of keys, got {overrides!r}")
    hints = typing.get_type_hints(type(obj))
    fields = {f.name for f in dataclasses.fields(obj)}
    changes = {}
    for key, value in overrides.items():
        path = f"{where}.{key}" if where else str(key)
        if key not in fields:
            raise ConfigError(f"unknown config key {path!r} (known: {', '.join(sorted(fields))})")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            changes[key] = apply_overrides(current, value, path)
        else:
            changes[key] = _coerce(value, hints[key], path)
    return dataclasses.replace(obj, **changes)


def load_config(preset: str = "quick", config_file: str | Path | None = None,
                overrides: Mapping[str, Any] | None = None) -> Preset:
    """The named preset with the YAML file's overrides, then ``overrides``, applied."""
    cfg = get_preset(preset)
    if config_file is not None:
        import yaml

        path = Path(config_file)
        try:
            data = yaml.safe_load(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"{path}: config file not found") from None
        except yaml.YAMLError as e:
            raise ConfigError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
        if data:
            try:
                cfg = apply_overrides(cfg, data)
            except ConfigError as e:
                raise ConfigError(f"{path}: {e}") from None
    if overrides:
        cfg = apply_overrides(cfg, overrides)
    return cfg


def preset_from_dict(data: Mapping[str, Any]) -> Preset:
    """Rebuild a :class:`Preset` from ``Preset.to_dict()`` output (as a run folder stores it).

    Raises:
        ConfigError: a key this version does not know, or a value of the wrong type.
    """
    return apply_overrides(Preset(), dict(data))
