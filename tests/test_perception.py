"""Perception: back-projection, cloud cleaning, pose estimates, segmentation backends.

Most tests run on synthetic RGB-D frames from a tiny analytic ray caster (a table plane and
boxes seen by two calibrated cameras), so the whole pipeline is checked against exact truth
without a renderer; a few `render` tests check the same against ManiSkill's own cameras.
"""

import json
import math

import numpy as np
import pytest
import torch

from psl_ms.sequencing.perception import (
    Perceiver,
    PerceptionConfig,
    Scene,
    backproject,
    capture_cameras,
    front_handle_part,
    handle_part,
    principal_axis_angle,
    statistical_outlier_mask,
    voxel_downsample,
)
from psl_ms.sequencing.segmentation import (
    ROBOT_BIT,
    clean_mask,
    fill_holes,
    label_bit,
    largest_component,
)

# ----------------------------------------------------------------------------------------------
# A synthetic RGB-D camera rig


def look_at_cv(eye, target) -> np.ndarray:
    """World → camera (OpenCV: x right, y down, z forward) extrinsic [3, 4]."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rot = np.stack([x, y, z])  # rows: camera axes in world
    return np.concatenate([rot, -(rot @ eye)[:, None]], axis=1)


def intrinsics(size: int, fov: float) -> np.ndarray:
    f = size / 2 / math.tan(fov / 2)
    return np.array([[f, 0, size / 2], [0, f, size / 2], [0, 0, 1.0]])


def ray_box(origin, dirs, lo, hi):
    """Distance along each ray to an axis-aligned box (inf if missed)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (lo - origin) / dirs
        t1 = (hi - origin) / dirs
    tmin = np.nanmax(np.minimum(t0, t1), axis=1)
    tmax = np.nanmin(np.maximum(t0, t1), axis=1)
    hit = (tmax >= tmin) & (tmax > 0)
    return np.where(hit, np.maximum(tmin, 0), np.inf)


def render(extrinsic, K, size, boxes):
    """Depth (int16 mm, [H, W, 1]) and segmentation ids ([H, W, 1]) of a plane z=0 (id 1) and
    boxes given as (id, lo, hi)."""
    rot, trans = extrinsic[:, :3], extrinsic[:, 3]
    eye = -rot.T @ trans
    v, u = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5, indexing="ij")
    cam_dirs = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    cam_dirs = cam_dirs.reshape(-1, 3)
    dirs = cam_dirs @ rot  # world directions (unnormalised: z_cam component is 1)
    origin = np.broadcast_to(eye, dirs.shape)
    best = np.full(len(dirs), np.inf)
    seg = np.zeros(len(dirs), dtype=np.int16)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_plane = np.where(dirs[:, 2] < 0, -eye[2] / dirs[:, 2], np.inf)
    best, seg = np.where(t_plane < best, t_plane, best), np.where(t_plane < best, 1, seg)
    for seg_id, lo, hi in boxes:
        t = ray_box(origin, dirs, np.asarray(lo, float), np.asarray(hi, float))
        seg = np.where(t < best, seg_id, seg)
        best = np.minimum(t, best)
    depth = np.where(np.isfinite(best), best, 0.0)  # t along dirs with z_cam = 1 is z-depth
    depth_mm = np.floor(depth * 1000).astype(np.int16)  # ManiSkill truncates to whole mm
    seg = np.where(depth > 0, seg, 0)
    return depth_mm.reshape(size, size, 1), seg.reshape(size, size, 1).astype(np.int16)


CUBE = (3, (0.02, -0.03, 0.0), (0.06, 0.01, 0.04))  # id, lo, hi: centre (0.04, -0.01, 0.02)
BAR = (4, (-0.20, 0.10, 0.0), (-0.10, 0.12, 0.02))  # 10 cm along x
ROBOT = (2, (-0.45, -0.05, 0.0), (-0.35, 0.05, 0.30))
EYES = {"global_left": (0.5, 0.5, 0.6), "global_right": (0.5, -0.5, 0.6)}


def synthetic_obs(boxes=(CUBE, BAR, ROBOT), size=96, fov=1.0, batch=1):
    obs = {"sensor_data": {}, "sensor_param": {}}
    K = intrinsics(size, fov)
    for cam, eye in EYES.items():
        ext = look_at_cv(eye, (0.0, 0.0, 0.05))
        depth, seg = render(ext, K, size, boxes)
        rgb = np.zeros((size, size, 3), np.uint8)
        rgb[..., 0] = (seg[..., 0] == CUBE[0]) * 200
        rep = lambda a: torch.as_tensor(np.repeat(a[None], batch, 0))  # noqa: E731
        obs["sensor_data"][cam] = {"depth": rep(depth), "segmentation": rep(seg), "rgb": rep(rgb)}
        obs["sensor_param"][cam] = {"intrinsic_cv": rep(K).float(),
                                    "extrinsic_cv": rep(ext).float()}
    return obs


VOCAB = {"cube": [CUBE[0]], "bar": [BAR[0]], "ghost": [99]}
ROBOT_IDS = [ROBOT[0]]


# ----------------------------------------------------------------------------------------------
# Geometry


def test_backprojection_recovers_known_points():
    size, K = 64, intrinsics(64, 1.0)
    ext = look_at_cv((0.6, 0.3, 0.5), (0.0, 0.0, 0.0))
    depth, _ = render(ext, K, size, [])
    world, valid = backproject(torch.as_tensor(depth)[None], torch.as_tensor(K)[None].float(),
                               torch.as_tensor(ext)[None].float())
    pts = world[0][valid[0]]
    assert valid.float().mean() > 0.9
    # Every pixel sees the plane z = 0; mm truncation puts points ≤ ~1.5 mm off it.
    assert pts[:, 2].abs().max() < 2e-3
    # A single known point: project it to a pixel centre, back-project that pixel.
    point = np.array([0.05, -0.02, 0.0])
    cam = ext[:, :3] @ point + ext[:, 3]
    u, v = K[0, 0] * cam[0] / cam[2] + K[0, 2], K[1, 1] * cam[1] / cam[2] + K[1, 2]
    img = np.zeros((1, size, size, 1), np.int16)
    iu, iv = int(u), int(v)
    centre = ext[:, :3].T @ (np.array([(iu + 0.5 - K[0, 2]) / K[0, 0] * cam[2],
                                       (iv + 0.5 - K[1, 2]) / K[1, 1] * cam[2], cam[2]])
                             - ext[:, 3])
    img[0, iv, iu, 0] = round(cam[2] * 1000)
    world, valid = backproject(torch.as_tensor(img), torch.as_tensor(K)[None].float(),
                               torch.as_tensor(ext)[None].float())
    assert valid.sum() == 1
    assert np.allclose(world[0][valid[0]][0].numpy(), centre, atol=1e-3)


def test_voxel_downsampling_averages_per_voxel_and_keeps_groups_apart():
    pts = torch.tensor([[0.001, 0.001, 0.001], [0.003, 0.003, 0.003],  # voxel (0,0,0)
                        [0.011, 0.001, 0.001],  # voxel (2,0,0)
                        [0.002, 0.002, 0.002]])  # voxel (0,0,0), other group
    groups = torch.tensor([0, 0, 0, 1])
    out, out_groups = voxel_downsample(pts, 0.005, groups, origin=torch.zeros(3))
    assert len(out) == 3
    row = [i for i in range(3) if out_groups[i] == 0 and out[i, 0] < 0.005][0]
    assert torch.allclose(out[row], torch.tensor([0.002, 0.002, 0.002]))
    assert sorted(out_groups.tolist()) == [0, 0, 1]
    dense = torch.rand(20000, 3) * 0.1
    vox, _ = voxel_downsample(dense, 0.005)
    assert len(vox) <= 21 ** 3 and len(vox) > 0.9 * 20 ** 3


def test_statistical_outliers_are_removed():
    gen = torch.Generator().manual_seed(0)
    cluster = torch.randn(500, 3, generator=gen) * 0.01
    far = torch.tensor([[0.5, 0.0, 0.0], [0.0, -0.4, 0.2], [0.3, 0.3, 0.3]])
    keep = statistical_outlier_mask(torch.cat([cluster, far]), 20, 2.0)
    assert not keep[-3:].any()
    assert keep[:-3].float().mean() > 0.9
    assert statistical_outlier_mask(torch.zeros(2, 3)).all()  # too few to judge: keep
    assert statistical_outlier_mask(torch.rand(8, 3)).shape == (8,)  # fewer than 20 neighbours


def test_outlier_scope_label_keeps_a_sparse_object_beside_a_dense_surface():
    """A few points of an object half hidden in the fingers, above a dense floor: the scene's
    statistics are the floor's and call them outliers; tested on their own they stay."""
    xs = torch.arange(0.0, 0.3, 0.005)
    floor = torch.stack(torch.meshgrid(xs, xs, indexing="ij"), -1).reshape(-1, 2)
    floor = torch.cat([floor, torch.zeros(len(floor), 1)], 1)
    can = torch.tensor([[0.15 + 0.012 * i, 0.15 + 0.012 * j, 0.1] for i in range(4)
                        for j in range(3)])
    points = {"can": can, "floor": floor}
    by_label = Scene.from_points(points, {"outlier_scope": "label"})
    by_scene = Scene.from_points(points, {"outlier_scope": "scene"})
    assert len(by_label.points("can")) == len(can)
    assert len(by_scene.points("can")) == 0
    assert len(by_scene.points("floor")) > 0.95 * len(floor)


@pytest.mark.parametrize("yaw", [0.0, 0.4, 1.2, -0.9, 2.5])
def test_principal_axis_yaw(yaw):
    gen = torch.Generator().manual_seed(1)
    local = torch.rand(400, 3, generator=gen) * torch.tensor([0.10, 0.02, 0.02])
    c, s = math.cos(yaw), math.sin(yaw)
    rot = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    angle, anisotropy = principal_axis_angle(local @ rot.T + torch.tensor([0.3, -0.1, 0.0]))
    expected = (yaw + math.pi / 2) % math.pi - math.pi / 2
    assert abs(math.remainder(angle - expected, math.pi)) < 0.05
    assert anisotropy > 0.8
    square = torch.rand(400, 3, generator=gen) * torch.tensor([0.05, 0.05, 0.02])
    assert principal_axis_angle(square)[1] < 0.3


def test_handle_part_finds_the_narrow_end_and_the_body():
    """A square ring (8.7 cm, 2 cm bars) with a 5 x 3.2 cm handle out along the ring's +x,
    turned by 2 rad: the grasp goes 2.5 cm in from the handle's tip, the body is the ring's."""
    gen = torch.Generator().manual_seed(0)
    ring = (torch.rand(3000, 3, generator=gen) - 0.5) * torch.tensor([0.087, 0.087, 0.02])
    ring = ring[(ring[:, :2].abs() > 0.0225).any(1)]
    handle = (torch.rand(300, 3, generator=gen) - 0.5) * torch.tensor([0.05, 0.032, 0.02])
    handle[:, 0] += 0.054
    yaw = 2.0
    rot = torch.tensor([[math.cos(yaw), -math.sin(yaw), 0.0],
                        [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    origin = torch.tensor([0.1, -0.2, 0.01])
    points = torch.cat([ring, handle]) @ rot.T + origin
    axis, _ = principal_axis_angle(points)
    grasp, body, direction = handle_part(points, axis, inset=0.025)
    assert abs(math.remainder(direction - yaw, 2 * math.pi)) < 0.05
    expected = rot @ torch.tensor([0.054, 0.0, 0.0]) + origin
    assert torch.linalg.norm(grasp - expected) < 0.006
    assert torch.linalg.norm(body[:2] - origin[:2]) < 0.01
    bar = torch.rand(500, 3, generator=gen) * torch.tensor([0.1, 0.02, 0.02])
    assert handle_part(bar, 0.0) is None  # both ends alike: no handle
    assert handle_part(points[:5], axis) is None


@pytest.mark.parametrize("tilt", [-0.125, 0.0, 0.125])
def test_front_handle_part_grasps_the_lever_in_from_its_free_end(tilt):
    """A door's lever handle seen from the front: a 15 x 3 x 4 cm lever 10 cm out from the
    door on a stem at one end, the door turned `tilt` from the approach: the grasp goes 4 cm in
    from the lever's free end, at its middle."""
    gen = torch.Generator().manual_seed(1)
    lever = (torch.rand(600, 3, generator=gen) - 0.5) * torch.tensor([0.15, 0.03, 0.04])
    lever += torch.tensor([-0.075, 0.10, 0.0])  # x along the door, y out of it toward the hand
    stem = (torch.rand(200, 3, generator=gen) - 0.5) * torch.tensor([0.05, 0.10, 0.05])
    stem += torch.tensor([0.0, 0.07, 0.0])
    stem = stem[stem[:, 1] < 0.085]  # behind the lever
    yaw = -math.pi / 2 + tilt  # the door's outward normal (its +y) along the world's +x
    rot = torch.tensor([[math.cos(yaw), -math.sin(yaw), 0.0],
                        [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    origin = torch.tensor([-0.05, -0.3, 0.275])
    points = torch.cat([lever, stem]) @ rot.T + origin
    approach = (-1.0, 0.0, 0.0)  # into the door: its -y at tilt 0
    grasp, _, direction = front_handle_part(points, approach, inset=0.04)
    expected = rot @ torch.tensor([-0.11, 0.10, 0.0]) + origin
    assert torch.linalg.norm(grasp - expected) < 0.008
    lever_dir = rot @ torch.tensor([-1.0, 0.0, 0.0])
    lever_yaw = math.atan2(lever_dir[1], lever_dir[0])
    assert abs(math.remainder(direction - lever_yaw, 2 * math.pi)) < 0.2
    assert front_handle_part(lever @ rot.T + origin, approach) is None  # no stem: no lever


def test_principal_axis_about_a_horizontal_axis():
    """A knob turning about x: its bar's angle in the y–z plane."""
    t = torch.linspace(-0.03, 0.03, 60)[:, None]
    direction = torch.tensor([[0.0, math.cos(0.7), math.sin(0.7)]])
    angle, _ = principal_axis_angle(t * direction, axis=(1.0, 0.0, 0.0))
    assert abs(angle - 0.7) < 1e-3


# ----------------------------------------------------------------------------------------------
# The pipeline on synthetic frames


def test_pipeline_estimates_box_positions_and_removes_the_robot():
    perceiver = Perceiver()  # the default estimator: centre of the points' extent
    scene = perceiver.observe(synthetic_obs(), VOCAB, ROBOT_IDS)
    est = scene.estimate("cube")
    assert est.valid and est.n_points > 20 and est.confidence > 0.5
    assert torch.linalg.norm(est.position - torch.tensor([0.04, -0.01, 0.02])) < 0.006
    bar = scene.estimate("bar")
    assert abs(math.remainder(bar.yaw - 0.0, math.pi)) < 0.1 and bar.yaw_confidence > 0.8
    # The mean of visible surface points leans towards the cameras (+x) and up.
    mean = Perceiver({"position_estimator": "mean"}).observe(
        synthetic_obs(), VOCAB, ROBOT_IDS).estimate("cube").position
    assert mean[0] > 0.04 and mean[2] > 0.02
    # Robot points exist, but none is in the collision cloud.
    robot = scene.robot_cloud
    assert len(robot) > 50
    cloud = scene.scene_cloud
    in_robot_box = ((cloud >= torch.tensor(ROBOT[1]) + 0.003)
                    & (cloud <= torch.tensor(ROBOT[2]) - 0.003)).all(-1)
    assert not in_robot_box.any()
    # The table is in the collision cloud, voxelised to ~5 mm.
    table = cloud[cloud[:, 2].abs() < 0.003]
    assert len(table) > 500
    # Dropping a label (a held object) leaves the rest.
    without = scene.cloud_without("cube")
    assert len(without) < len(cloud)
    assert torch.cdist(without, scene.points("cube")).min() > 1e-6


def test_empty_and_tiny_masks_give_counted_zero_confidence():
    perceiver = Perceiver()
    scene = perceiver.observe(synthetic_obs(), VOCAB, ROBOT_IDS)
    ghost = scene.estimate("ghost")  # in the vocabulary, not in view
    assert not ghost.valid and ghost.confidence == 0 and ghost.n_points == 0
    assert torch.isnan(ghost.position).all()
    tiny = Scene.from_points({"speck": torch.rand(3, 3) * 0.001}, {"min_points": 5})
    assert not tiny.estimate("speck").valid
    assert perceiver.stats["empty_mask"] == 1 and tiny.stats["tiny_mask"] == 1
    with pytest.raises(KeyError, match="not in the scene"):
        scene.estimate("unicorn")


def test_nothing_in_view_is_an_empty_scene_not_a_crash():
    obs = synthetic_obs()
    for cam in obs["sensor_data"].values():
        cam["depth"].zero_()
    scene = Perceiver().observe(obs, VOCAB, ROBOT_IDS)
    assert len(scene.cloud) == 0 and len(scene.scene_cloud) == 0
    assert not scene.estimate("cube").valid


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_pipeline_on_cuda_matches_cpu():
    obs = synthetic_obs(batch=2)
    cpu = Perceiver().observe_batch(obs, VOCAB, ROBOT_IDS)
    gpu = Perceiver(device="cuda").observe_batch(obs, VOCAB, ROBOT_IDS)
    for a, b in zip(cpu, gpu, strict=True):
        assert b.cloud.is_cuda
        assert torch.allclose(a.estimate("cube").position, b.estimate("cube").position.cpu(),
                              atol=1e-4)
        assert abs(len(a.scene_cloud) - len(b.scene_cloud)) <= 0.01 * len(a.scene_cloud)


def test_only_labels_fast_path_matches_full_cloud():
    obs = synthetic_obs()
    full = Perceiver().observe(obs, VOCAB, ROBOT_IDS)
    fast = Perceiver().observe(obs, VOCAB, ROBOT_IDS, scene_cloud=False)
    assert len(fast.cloud) < len(full.cloud) / 3
    assert torch.allclose(full.estimate("cube").position, fast.estimate("cube").position)
    with pytest.raises(RuntimeError):
        fast.scene_cloud  # noqa: B018


def test_batched_observation_gives_one_scene_per_env():
    obs = synthetic_obs(batch=3)
    scenes = Perceiver().observe_batch(obs, VOCAB, ROBOT_IDS)
    single = Perceiver().observe(obs, VOCAB, ROBOT_IDS, env_idx=2)
    assert len(scenes) == 3
    for s in scenes:
        assert torch.allclose(s.estimate("cube").position, single.estimate("cube").position)
        assert len(s.cloud) == len(single.cloud)


def test_pose_noise_has_the_configured_spread_and_seed():
    obs = synthetic_obs()
    clean = Perceiver().observe(obs, VOCAB, ROBOT_IDS).estimate("cube").position
    noisy = Perceiver({"pose_noise_sigma": 0.05, "noise_seed": 3})
    scene = noisy.observe(obs, VOCAB, ROBOT_IDS)
    draws = torch.stack([scene.estimate("cube").position for _ in range(2000)])
    assert (draws.std(0) - 0.05).abs().max() < 0.005
    assert (draws.mean(0) - clean).abs().max() < 0.005
    assert torch.allclose(scene.estimate("cube", noise=False).position, clean)
    again = Perceiver({"pose_noise_sigma": 0.05, "noise_seed": 3}).observe(obs, VOCAB, ROBOT_IDS)
    assert torch.allclose(again.estimate("cube").position, draws[0])


def test_missing_camera_and_bad_config_are_clear_errors():
    obs = synthetic_obs()
    with pytest.raises(KeyError, match="not in the observation"):
        Perceiver({"cameras": ["hand_camera"]}).observe(obs, VOCAB, ROBOT_IDS)
    with pytest.raises(KeyError, match="unknown perception keys"):
        PerceptionConfig.from_cfg({"voxel": 0.01})
    with pytest.raises(ValueError, match="position_estimator"):
        PerceptionConfig.from_cfg({"position_estimator": "median"})
    with pytest.raises(ValueError, match="backend"):
        Perceiver({"segmentation": {"backend": "oracle"}})


def test_default_config_file_builds_perceiver_and_conditions():
    from importlib.resources import files

    from omegaconf import OmegaConf

    from psl_ms.sequencing.conditions import StageConditions

    cfg = OmegaConf.load(files("psl_ms") / "conf" / "sequencer" / "default.yaml")
    perceiver = Perceiver(cfg.perception)
    assert perceiver.cfg.voxel_size == 0.005 and perceiver.cfg.outlier_neighbors == 20
    assert perceiver.cfg.cameras == ("global_left", "global_right")
    conditions = StageConditions(cfg.conditions)
    assert conditions.source in ("vision", "sim")


# ----------------------------------------------------------------------------------------------
# Segmentation


def test_mask_cleanup_fills_holes_and_keeps_the_largest_blob():
    mask = np.zeros((40, 40), bool)
    mask[5:25, 5:25] = True
    mask[12:16, 12:16] = False  # a hole
    mask[30:33, 30:33] = True  # a speck
    assert fill_holes(mask)[13, 13] and not mask[13, 13]
    assert not largest_component(mask)[31, 31]
    cleaned = clean_mask(mask)
    assert cleaned[13, 13] and not cleaned[31, 31] and cleaned.sum() == 400
    assert not clean_mask(np.zeros((5, 5), bool)).any()


def test_sim_segmenter_bits():
    obs = synthetic_obs()
    images = obs["sensor_data"]["global_left"]
    from psl_ms.sequencing.segmentation import SimSegmenter

    bits = SimSegmenter(torch.device("cpu")).bits(images, list(VOCAB), VOCAB, ROBOT_IDS)
    seg = images["segmentation"][..., 0]
    assert torch.equal((bits & ROBOT_BIT) != 0, seg == ROBOT[0])
    assert torch.equal((bits & label_bit(0)) != 0, seg == CUBE[0])
    assert not ((bits & label_bit(2)) != 0).any()


@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory):
    """A randomly initialised OWL-ViT and SAM, saved as a user's local weights would be."""
    from transformers import (
        CLIPTokenizer,
        OwlViTConfig,
        OwlViTForObjectDetection,
        OwlViTImageProcessor,
        OwlViTProcessor,
        SamConfig,
        SamImageProcessor,
        SamModel,
        SamProcessor,
    )

    root = tmp_path_factory.mktemp("models")
    torch.manual_seed(0)
    chars = "abcdefghijklmnopqrstuvwxyz"
    vocab = {"!": 0, "<|startoftext|>": 1, "<|endoftext|>": 2}
    vocab.update({c: len(vocab) + i for i, c in enumerate(chars)})
    vocab.update({c + "</w>": len(vocab) + i for i, c in enumerate(chars)})
    (root / "vocab.json").write_text(json.dumps(vocab))
    (root / "merges.txt").write_text("#version: 0.2\n")
    tokenizer = CLIPTokenizer(str(root / "vocab.json"), str(root / "merges.txt"),
                              pad_token="!")
    det = root / "owlvit"
    OwlViTForObjectDetection(OwlViTConfig(
        text_config=dict(vocab_size=len(vocab), hidden_size=32, intermediate_size=37,
                         num_hidden_layers=1, num_attention_heads=2, max_position_embeddings=16,
                         bos_token_id=1, eos_token_id=2, pad_token_id=0),
        vision_config=dict(image_size=64, patch_size=16, hidden_size=32, intermediate_size=37,
                           num_hidden_layers=1, num_attention_heads=2),
        projection_dim=32)).save_pretrained(det)
    OwlViTProcessor(image_processor=OwlViTImageProcessor(
        size={"height": 64, "width": 64}, crop_size={"height": 64, "width": 64}),
        tokenizer=tokenizer).save_pretrained(det)
    sam = root / "sam"
    SamModel(SamConfig(
        vision_config=dict(hidden_size=32, intermediate_size=37, num_hidden_layers=2,
                           num_attention_heads=2, image_size=64, patch_size=8,
                           output_channels=16, global_attn_indexes=[1], window_size=4,
                           mlp_dim=37, num_pos_feats=8),
        prompt_encoder_config=dict(hidden_size=16, image_size=64, patch_size=8,
                                   mask_input_channels=4),
        mask_decoder_config=dict(hidden_size=16, mlp_dim=32, num_hidden_layers=2,
                                 num_attention_heads=2, iou_head_hidden_dim=16),
    )).save_pretrained(sam)
    SamProcessor(SamImageProcessor(size={"longest_edge": 64},
                                   pad_size={"height": 64, "width": 64})).save_pretrained(sam)
    return det, sam


@pytest.mark.parametrize("use_sam", [True, False])
def test_model_backend_from_local_weights(tiny_models, use_sam):
    det, sam = tiny_models
    seg_cfg = {"backend": "model", "detector_path": str(det), "box_threshold": 0.0,
               "sam_path": str(sam) if use_sam else None}
    perceiver = Perceiver({"segmentation": seg_cfg})
    obs = synthetic_obs(size=64)
    images = obs["sensor_data"]["global_left"]
    bits = perceiver.segmenter.bits(images, ["cube", "bar"], VOCAB, ROBOT_IDS)
    assert bits.shape == (1, 64, 64) and bits.dtype == torch.long
    import cv2

    for bit in (label_bit(0), label_bit(1)):
        mask = ((bits[0] & bit) != 0).numpy().astype(np.uint8)
        # Threshold 0 keeps every box, so each label gets its best one; a random SAM may turn
        # it into nothing, a box never.
        assert mask.any() or use_sam
        if mask.any():
            assert cv2.connectedComponents(mask, connectivity=8)[0] == 2  # one blob + background
            assert np.array_equal(fill_holes(mask.astype(bool)), mask.astype(bool))
    scene = perceiver.observe(obs, {"cube": [], "bar": []}, [])
    est = scene.estimate("cube")
    assert est.n_points > 0 or (use_sam and not est.valid)


def test_model_backend_with_no_detection_is_a_counted_empty_mask(tiny_models):
    det, _ = tiny_models
    perceiver = Perceiver({"segmentation": {"backend": "model", "detector_path": str(det),
                                            "box_threshold": 1.1}})
    scene = perceiver.observe(synthetic_obs(size=64), {"cube": []}, [])
    est = scene.estimate("cube")
    assert not est.valid and perceiver.stats["empty_mask"] == 1


def test_model_backend_needs_a_local_path():
    with pytest.raises(ValueError, match="detector_path"):
        Perceiver({"segmentation": {"backend": "model"}})


# ----------------------------------------------------------------------------------------------
# Against ManiSkill's renderer


@pytest.mark.render
def test_maniskill_cameras_backproject_and_estimate(make_env):
    env = make_env("Lift-v1", obs_mode="rgb+depth+segmentation+position", render_backend="cpu")
    obs, _ = env.reset(seed=0)
    task = env.unwrapped
    for cam in ("global_left", "global_right"):
        data, param = obs["sensor_data"][cam], obs["sensor_param"][cam]
        world, valid = backproject(data["depth"], param["intrinsic_cv"], param["extrinsic_cv"])
        position = data["position"].float() / 1000  # ManiSkill's own camera-frame points
        n = position.shape[1] * position.shape[2]
        homo = torch.cat([position[..., :3].reshape(1, n, 3), torch.ones(1, n, 1)], -1)
        truth = (homo @ param["cam2world_gl"].transpose(1, 2))[..., :3]
        assert (world - truth).norm(dim=-1)[valid].max() < 2.5e-3
    vocab = {label: task.segmentation_ids(label) for label in task.vocabulary}
    perceiver = Perceiver()
    scene = perceiver.observe(obs, vocab, task.robot_segmentation_ids())
    est = scene.estimate("red cube")
    assert est.valid
    assert torch.linalg.norm(est.position - task.object_pose("red cube").p[0]) < 0.01
    assert len(scene.robot_cloud) > 100
    # Rendering only the global cameras from a state-mode env gives the same frames.
    captured = capture_cameras(env, ["global_left", "global_right"])
    assert torch.equal(captured["sensor_data"]["global_left"]["depth"],
                       obs["sensor_data"]["global_left"]["depth"])
    again = perceiver.observe(captured, vocab, task.robot_segmentation_ids())
    assert torch.allclose(again.estimate("red cube").position, est.position)


@pytest.mark.render
@pytest.mark.parametrize("seed", [0, 3])
def test_door_lever_estimate_keeps_its_sparsely_seen_end(make_env, seed):
    """A lever is long and thin, and each camera sees a different end: at 128 px the outlier
    test cut one end off (4 cm off at these seeds); the Door's 256 px cameras keep it.
    Reference: the box of the exactly rendered visible surface (true segmentation)."""
    env = make_env("Door-v1", render_backend="cpu")
    env.reset(seed=seed)
    task = env.unwrapped
    cams = ["global_left", "global_right"]
    frames = capture_cameras(env, cams, ("depth", "segmentation", "position"))
    ids = torch.as_tensor(task.segmentation_ids("door handle"))
    visible = []
    for cam in cams:
        data, param = frames["sensor_data"][cam], frames["sensor_param"][cam]
        pos = data["position"][0].float().reshape(-1, 3) / 1000
        world = pos @ param["cam2world_gl"][0, :3, :3].T + param["cam2world_gl"][0, :3, 3]
        visible.append(world[torch.isin(data["segmentation"][0].reshape(-1).long(), ids)])
    visible = torch.cat(visible)
    reference = (torch.quantile(visible, 0.02, 0) + torch.quantile(visible, 0.98, 0)) / 2
    vocab = {label: task.segmentation_ids(label) for label in task.vocabulary}
    scene = Perceiver().observe(frames, vocab, task.robot_segmentation_ids())
    assert torch.linalg.norm(scene.estimate("door handle").position - reference) < 0.01
    # The grasp the Seq reaches for from the front: on the lever, 4 cm in from its free end.
    est = scene.estimate("door handle", noise=False, approach=task.approach["door handle"])
    assert torch.linalg.norm(est.grasp - task.handle_grasp_position()[0]) < 0.015
