"""The grasp classifier: network shape, checkpoints, scorers, the training loop and its metric."""
import dataclasses
import os
import pickle

import numpy as np
import pytest
import torch

from gpd.config import ImageConfig
from gpd.encoding.layout import CHANNEL_LAYOUTS
from gpd.errors import GpdInputError
from gpd.scoring.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from gpd.scoring.lenet import LeNet, flatten_size
from gpd.scoring.scorers import AntipodalScorer, LeNetScorer
from gpd.train import TrainConfig, recall_at_precision, save_trained, train_lenet
from gpd.types import HandGeometry, Grasps


def _model(channels=15, size=60, seed=0):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return LeNet(channels, size).eval()


def _images(rng, m, channels=15, size=60):
    return rng.integers(0, 256, (m, channels, size, size), dtype=np.uint8)


def _saved(tmp_path, channels=15, image=None, hand=None, name="model.pt"):
    image = image or ImageConfig(channels=channels)
    hand = hand or HandGeometry()
    path = tmp_path / name
    save_checkpoint(path, _model(image.num_channels, image.size), image, hand, training={"epochs": 3, "n": np.int64(5)})
    return path


def _grasps(antipodal):
    m = len(antipodal)
    return Grasps(np.tile(np.eye(4), (m, 1, 1)), np.zeros(m), np.full(m, np.nan), np.zeros((m, 3)), antipodal)


def _assert_one_line_error(excinfo, path):
    msg = str(excinfo.value)
    assert "\n" not in msg and str(path) in msg, msg


# ---------------------------------------------------------------- the network


@pytest.mark.parametrize("channels", [15, 12, 3, 1])
def test_lenet_logits_shape_and_softmax(channels):
    model = _model(channels)
    x = torch.rand(4, channels, 60, 60)
    with torch.no_grad():
        logits = model(x)
    assert logits.shape == (4, 2)
    p = torch.softmax(logits, 1)
    assert torch.allclose(p.sum(1), torch.ones(4))
    assert model.flatten_size == 7200 and model.fc1.in_features == 7200


def test_lenet_flatten_size_other_sizes():
    assert flatten_size(60) == 12 * 12 * 50
    assert flatten_size(32) == 5 * 5 * 50
    assert flatten_size(16) == 1 * 1 * 50
    with pytest.raises(ValueError):
        LeNet(3, image_size=15)
    model = LeNet(2, image_size=33, conv1=4, conv2=6, hidden=8)
    assert model(torch.zeros(3, 2, 33, 33)).shape == (3, 2)
    assert LeNet(**model.model_args).state_dict().keys() == model.state_dict().keys()


def test_lenet_default_init_is_seeded():
    a, b, c = _model(3, seed=1), _model(3, seed=1), _model(3, seed=2)
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))
    assert not torch.equal(a.conv1.weight, c.conv1.weight)


def test_lenet_overfits_a_tiny_batch():
    rng = np.random.default_rng(3)
    x = torch.from_numpy(_images(rng, 16, 3)).float() / 255
    y = torch.from_numpy(np.r_[np.zeros(8), np.ones(8)].astype(np.int64)[rng.permutation(16)])
    model = _model(3).train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    accuracy = 0.0
    for step in range(300):
        logits = model(x)
        accuracy = float((logits.argmax(1) == y).float().mean())
        if accuracy == 1.0:
            break
        opt.zero_grad()
        torch.nn.functional.cross_entropy(logits, y).backward()
        opt.step()
    assert accuracy == 1.0, f"{accuracy} after {step} steps"


# ---------------------------------------------------------------- checkpoints


def test_checkpoint_round_trip_gives_identical_scores(tmp_path):
    rng = np.random.default_rng(4)
    image = ImageConfig(channels=12, depth=0.05, dilate=False)
    hand = HandGeometry(outer_diameter=0.11)
    model = _model(12)
    path = tmp_path / "model.pt"
    save_checkpoint(path, model, image, hand, training={"epochs": 7, "acc": np.float32(0.5), "n": [1, 2]})
    ck = load_checkpoint(path)
    assert ck.image_config == image and ck.hand == hand
    assert ck.input_scale == 1 / 255 and ck.path == str(path)
    assert ck.training == {"epochs": 7, "acc": 0.5, "n": [1, 2]}
    assert ck.channel_names == CHANNEL_LAYOUTS[12]
    assert not ck.model.training
    images = _images(rng, 150, 12)
    before = LeNetScorer(Checkpoint(model, image, hand, 1 / 255)).score_images(images)
    after = LeNetScorer(ck).score_images(images)
    assert before.dtype == np.float64 and before.shape == (150,)
    assert before.tobytes() == after.tobytes()
    assert np.all((before >= 0) & (before <= 1)) and np.ptp(before) > 0
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


#: The model shipped until commit e609f17 (written before layouts had names), kept as
#: models/gpd_lenet_15_isolated.pt when gpd_lenet_15.pt was fine-tuned on table scenes.
SHIPPED = os.path.join(os.path.dirname(__file__), "..", "models", "gpd_lenet_15_isolated.pt")
GOLDEN_IMAGES = os.path.join(os.path.dirname(__file__), "golden", "images_cylinder.npz")
#: The shipped model's scores of the 12 golden images, with 1 thread, made by the code before
#: layouts had names (commit e609f17).
SHIPPED_GOLDEN_SCORES = [0.9835310578346252, 0.8920919299125671, 0.9971760511398315, 0.9882651567459106,
                         0.9113917350769043, 0.996991753578186, 0.9837014079093933, 0.8992041349411011,
                         0.9974237680435181, 0.9832921624183655, 0.8887410163879395, 0.997273862361908]


def test_shipped_checkpoint_without_a_layout_name_loads_and_scores_as_before():
    raw = torch.load(SHIPPED, weights_only=True)
    assert "layout" not in raw and raw["image"]["channels"] == 15  # written before layouts had names
    ck = load_checkpoint(SHIPPED)
    assert ck.image_config.channels == 15 and ck.layout == "15" and ck.channel_names == CHANNEL_LAYOUTS["15"]
    assert ck.describe() == "15-channel 60 px images"
    images = np.load(GOLDEN_IMAGES)["images"]
    p = LeNetScorer(ck, threads=1).score_images(images)
    np.testing.assert_allclose(p, SHIPPED_GOLDEN_SCORES, rtol=1e-6, atol=1e-7)
    by_hand = LeNet(**raw["model_args"]).eval()  # the raw weights, no checkpoint code involved
    by_hand.load_state_dict(raw["state_dict"])
    hand_p = LeNetScorer(Checkpoint(by_hand, ImageConfig(), HandGeometry(), raw["input_scale"]), threads=1)
    assert hand_p.score_images(images).tobytes() == p.tobytes()


def test_approach3_checkpoint_records_its_layout_and_is_rebuilt_from_it(tmp_path):
    rng = np.random.default_rng(8)
    image = ImageConfig(channels="approach3")
    model = _model(3)
    path = tmp_path / "a3.pt"
    save_checkpoint(path, model, image, HandGeometry())
    raw = torch.load(path, weights_only=True)
    assert raw["layout"] == "approach3" and raw["image"]["channels"] == "approach3"
    assert raw["channel_names"] == ["p1_occupied", "p1_unobserved", "p1_union"]
    ck = load_checkpoint(path)
    assert ck.image_config == image and ck.layout == "approach3" and ck.model.in_channels == 3
    assert ck.describe() == "approach3-layout 3-channel 60 px images"
    images = _images(rng, 70, 3)
    before = LeNetScorer(Checkpoint(model, image, HandGeometry(), 1 / 255)).score_images(images)
    assert LeNetScorer(ck).score_images(images).tobytes() == before.tobytes()
    # the same channel count, another layout: refused both ways
    with pytest.raises(GpdInputError, match="trained on approach3-layout 3-channel 60 px images, but the "
                                            "encoder makes 3-channel images"):
        ck.check_compatible(ImageConfig(channels=3), HandGeometry())
    with pytest.raises(GpdInputError, match="encoder makes approach3-layout 3-channel images"):
        load_checkpoint(_saved(tmp_path, 3)).check_compatible(image, HandGeometry())
    ck.check_compatible(ImageConfig(channels="approach3"), HandGeometry())
    with pytest.raises(GpdInputError, match="unobserved_voxel"):  # approach3 has unobserved channels
        ck.check_compatible(ImageConfig(channels="approach3", unobserved_voxel=0.002), HandGeometry())
    with pytest.raises(ValueError, match="approach3-layout 3-channel"):
        save_checkpoint(tmp_path / "x.pt", _model(15), image, HandGeometry())


def test_checkpoint_overwrite_is_atomic_replace(tmp_path):
    path = _saved(tmp_path)
    inode = os.stat(path).st_ino
    save_checkpoint(path, _model(15, seed=9), ImageConfig(), HandGeometry())
    assert os.stat(path).st_ino != inode  # a new file renamed over, not rewritten in place
    assert torch.equal(load_checkpoint(path).model.conv1.weight, _model(15, seed=9).conv1.weight)
    with pytest.raises(GpdInputError):
        save_checkpoint(tmp_path / "no" / "such" / "dir.pt", _model(15), ImageConfig(), HandGeometry())


def test_save_refuses_a_model_not_matching_the_image_config(tmp_path):
    with pytest.raises(ValueError):
        save_checkpoint(tmp_path / "m.pt", _model(3), ImageConfig(channels=15), HandGeometry())
    assert not (tmp_path / "m.pt").exists()


def test_check_compatible(tmp_path):
    path = _saved(tmp_path)
    ck = load_checkpoint(path)
    ck.check_compatible(ImageConfig(), HandGeometry())  # the same settings pass
    with pytest.raises(GpdInputError, match="trained on 15-channel 60 px images, but the encoder makes 12-channel images") as e:
        ck.check_compatible(ImageConfig(channels=12), HandGeometry())
    _assert_one_line_error(e, path)
    with pytest.raises(GpdInputError, match="48 px") as e:
        ck.check_compatible(ImageConfig(size=48), HandGeometry())
    _assert_one_line_error(e, path)
    with pytest.raises(GpdInputError, match=r"image volume.*image\.width") as e:
        ck.check_compatible(ImageConfig(width=0.08), HandGeometry())
    _assert_one_line_error(e, path)
    with pytest.raises(GpdInputError, match=r"image\.unobserved_voxel"):
        ck.check_compatible(ImageConfig(unobserved_voxel=0.002), HandGeometry())
    with pytest.raises(GpdInputError, match=r"image\.dilate"):
        ck.check_compatible(ImageConfig(dilate=False), HandGeometry())
    with pytest.raises(GpdInputError, match=r"hand geometry.*hand\.finger_width") as e:
        ck.check_compatible(ImageConfig(), HandGeometry(finger_width=0.012))
    _assert_one_line_error(e, path)
    # without unobserved channels the unobserved volume's settings do not matter
    ck12 = load_checkpoint(_saved(tmp_path, 12, name="m12.pt"))
    ck12.check_compatible(ImageConfig(channels=12, unobserved_voxel=0.002), HandGeometry())


def test_load_refuses_broken_files(tmp_path):
    good = _saved(tmp_path)
    raw = good.read_bytes()
    cases = {}
    cases["random.pt"] = np.random.default_rng(5).integers(0, 256, 5000, dtype=np.uint8).tobytes()
    cases["empty.pt"] = b""
    cases["half.pt"] = raw[: len(raw) // 2]
    cases["short.pt"] = raw[:100]
    cases["no_tail.pt"] = raw[:-10]
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
    torch.save({"a": torch.zeros(3)}, tmp_path / "other.pt")
    torch.save(torch.zeros(3), tmp_path / "tensor.pt")
    with open(tmp_path / "object.pt", "wb") as f:
        pickle.dump(Exception("not a checkpoint"), f, protocol=2)  # refused by weights_only
    for name in [*cases, "other.pt", "tensor.pt", "object.pt", "missing.pt"]:
        with pytest.raises(GpdInputError) as e:
            load_checkpoint(tmp_path / name)
        _assert_one_line_error(e, tmp_path / name)
    with pytest.raises(GpdInputError, match="no such file"):
        load_checkpoint(tmp_path / "missing.pt")
    with pytest.raises(GpdInputError, match="format tag"):
        load_checkpoint(tmp_path / "other.pt")
    with pytest.raises(GpdInputError):
        load_checkpoint(tmp_path)  # a directory


def _tampered(tmp_path, change, name="bad.pt"):
    data = torch.load(_saved(tmp_path), weights_only=True)
    change(data)
    torch.save(data, tmp_path / name)
    return tmp_path / name


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("state_dict"), "lacks state_dict"),
    (lambda d: d.pop("hand"), "lacks hand"),
    (lambda d: d.update(format="something-else"), "format tag"),
    (lambda d: d.update(version=99), "newer"),
    (lambda d: d["model_args"].update(hidden=400), "fc1.weight has shape"),
    (lambda d: d["state_dict"].pop("fc2.bias"), "missing fc2.bias"),
    (lambda d: d["state_dict"].update(extra=torch.zeros(1)), "unexpected extra"),
    (lambda d: d["state_dict"]["conv1.weight"].fill_(float("nan")), "not finite"),
    (lambda d: d.update(channel_names=list(reversed(d["channel_names"]))), "layout"),
    (lambda d: d["image"].update(channels=12), "layout"),
    (lambda d: d.update(layout="approach3"), "layout 'approach3' disagrees"),
    (lambda d: d.update(layout="approach9"), "unknown channel layout"),
    (lambda d: d["image"].update(channels="approach3"), "disagrees"),
    (lambda d: d["image"].update(size=50), "60 px"),
    (lambda d: d["image"].update(channels=7), "invalid 'image'"),
    (lambda d: d["image"].update(colour=1), "unknown 'image'"),
    (lambda d: d["hand"].update(depth=-1.0), "invalid 'hand'"),
    (lambda d: d["model_args"].update(kernel=3), "model_args"),
    (lambda d: d.update(model_class="ResNet"), "model class"),
    (lambda d: d.update(input_scale=0.0), "input_scale"),
])
def test_load_refuses_inconsistent_checkpoints(tmp_path, change, message):
    path = _tampered(tmp_path, change)
    with pytest.raises(GpdInputError, match=message) as e:
        load_checkpoint(path)
    _assert_one_line_error(e, path)


# ---------------------------------------------------------------- scorers


def test_lenet_scorer_batches_threads_and_determinism(tmp_path):
    rng = np.random.default_rng(6)
    scorer = LeNetScorer.from_path(_saved(tmp_path, 3), batch_size=16, threads=1)
    assert scorer.needs_images and scorer.image_config == ImageConfig(channels=3)
    images = _images(rng, 37, 3)
    threads = torch.get_num_threads()
    p = scorer.score_images(images)
    assert torch.get_num_threads() == threads  # restored
    assert p.tobytes() == scorer.score_images(images.copy()).tobytes()
    # padding the last batch: a grasp's score does not depend on the others scored with it
    assert p[5:9].tobytes() == scorer.score_images(images[5:9]).tobytes()
    assert p[20:].tobytes() == scorer.score_images(images[20:]).tobytes()
    # another batch size changes at most the last bits; and the probabilities are the model's
    with torch.no_grad():
        ref = torch.softmax(scorer.checkpoint.model(torch.from_numpy(images).float() / 255), 1)[:, 1].numpy()
    np.testing.assert_allclose(p, ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(LeNetScorer(scorer.checkpoint, batch_size=64).score_images(images), p, atol=1e-6)
    assert scorer.score_images(images[:0]).shape == (0,)
    grasps = _grasps(np.full(37, -1, np.int8))
    scored = scorer.score(grasps, images)
    assert np.array_equal(scored.score, p) and np.isnan(grasps.score).all()
    with pytest.raises(GpdInputError):
        scorer.score(grasps, images[:3])
    with pytest.raises(GpdInputError, match="shape"):
        scorer.score_images(_images(rng, 2, 15))
    with pytest.raises(GpdInputError, match="uint8"):
        scorer.score_images(images.astype(np.float32))


def test_antipodal_scorer():
    scorer = AntipodalScorer()
    assert not scorer.needs_images and scorer.image_config is None
    grasps = _grasps(np.array([0, 2, 1, 2, 0], np.int8))
    scored = scorer.score(grasps)
    assert np.array_equal(scored.score, [0.0, 1.0, 0.5, 1.0, 0.0])
    assert np.array_equal(scored.sorted_by_score().antipodal, [2, 2, 1, 0, 0])
    assert len(scorer.score(Grasps.empty())) == 0
    with pytest.raises(GpdInputError, match="1 of 5 grasps"):
        scorer.score(_grasps(np.array([0, 2, -1, 2, 0], np.int8)))


# ---------------------------------------------------------------- metric and training


def test_recall_at_precision_known_answers():
    # perfectly separated: all positives above all negatives
    assert recall_at_precision([0.9, 0.8, 0.3, 0.1], [1, 1, 0, 0]) == 1.0
    # the top negative at 0.95 caps precision: >= 0.99 is never reached
    assert recall_at_precision([0.95, 0.9, 0.8], [0, 1, 1]) == 0.0
    # 3 of 4 positives lie above the first negative; the 4th is below it
    assert recall_at_precision([0.9, 0.8, 0.7, 0.6, 0.5], [1, 1, 1, 0, 1]) == 0.75
    # a tie between a positive and a negative is predicted together: precision 1/2 there
    assert recall_at_precision([0.9, 0.5, 0.5], [1, 1, 0]) == 0.5
    # exactly at the target: 98 positives, a negative, a positive (99/100 = 0.99, recall 99/100),
    # then two negatives and the last positive (100/103 < 0.99)
    s = np.linspace(1, 0, 103)
    y = np.r_[np.ones(98), 0, 1, 0, 0, 1]
    assert recall_at_precision(s, y) == 99 / 100
    assert recall_at_precision(s, y, precision=0.995) == 98 / 100  # only above the first negative
    assert recall_at_precision(s, y, precision=0.97) == 1.0  # 100/103 >= 0.97
    assert recall_at_precision(s[::-1], y[::-1]) == recall_at_precision(s, y)  # order-free
    assert recall_at_precision([0.2, 0.1], [0, 0]) == 0.0  # no positives
    assert recall_at_precision([0.2, 0.9], [1, 0], precision=0.5) == 1.0  # 1/2 >= 0.5 at 0.2
    with pytest.raises(ValueError):
        recall_at_precision([0.1, np.nan], [0, 1])


def _squares(rng, m, channels=3, size=60):
    """Class 1: a bright 12 px square in the top half; class 0: in the bottom half; noise."""
    images = rng.integers(0, 60, (m, channels, size, size), dtype=np.uint8)
    labels = rng.integers(0, 2, m)
    for i, y in enumerate(labels):
        r = rng.integers(0, size // 2 - 12) + (0 if y == 1 else size // 2)
        c = rng.integers(0, size - 12)
        images[i, :, r:r + 12, c:c + 12] = rng.integers(180, 256, (channels, 12, 12), dtype=np.uint8)
    return images, labels


def test_train_lenet_learns_a_separable_task(tmp_path):
    image = ImageConfig(channels=3)
    images, labels = _squares(np.random.default_rng(7), 400)
    val = _squares(np.random.default_rng(8), 200)
    lines = []
    model, history = train_lenet(images, labels, image, HandGeometry(), TrainConfig(epochs=2), val=val,
                                 log=lines.append, rng=np.random.default_rng(0))
    assert len(lines) == 2 and lines[0].startswith("epoch 1/2")
    accs = [row["val_accuracy"] for row in history["epochs"]]
    assert history["val_accuracy"] == max(accs) > 0.9
    assert history["best_epoch"] == accs.index(max(accs)) + 1
    assert history["counts"]["train_positives"] + history["counts"]["train_negatives"] == 400
    # the returned weights are the best epoch's: its accuracy is reproduced
    p = LeNetScorer(Checkpoint(model, image, HandGeometry(), 1 / 255)).score_images(val[0])
    assert np.mean((p > 0.5) == val[1]) == pytest.approx(history["val_accuracy"])
    save_trained(tmp_path / "m.pt", model, history, image, HandGeometry(), {"objects": 1})
    ck = load_checkpoint(tmp_path / "m.pt")
    assert ck.training["counts"]["objects"] == 1 and ck.training["epochs"] == 2
    assert ck.training["val_accuracy"] == history["val_accuracy"]


def test_train_lenet_is_deterministic():
    image = ImageConfig(channels=1, size=32)
    images, labels = _squares(np.random.default_rng(9), 80, channels=1, size=32)
    cfg = TrainConfig(epochs=2, batch_size=16, val_fraction=0.25)
    global_state = torch.random.get_rng_state()
    a, ha = train_lenet(images, labels, image, config=cfg, rng=np.random.default_rng(1))
    assert torch.equal(torch.random.get_rng_state(), global_state)  # caller's RNG untouched
    b, hb = train_lenet(images, labels, image, config=cfg, rng=np.random.default_rng(1))
    c, _ = train_lenet(images, labels, image, config=cfg, rng=np.random.default_rng(2))
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not torch.equal(sa["fc1.weight"], sc["fc1.weight"])
    assert [r["train_loss"] for r in ha["epochs"]] == [r["train_loss"] for r in hb["epochs"]]
    assert ha["counts"]["val_positives"] + ha["counts"]["val_negatives"] == 20  # stratified 25 %
    # the seed in the config is the default generator
    d, _ = train_lenet(images, labels, image, config=dataclasses.replace(cfg, seed=1))
    assert all(torch.equal(sa[k], v) for k, v in d.state_dict().items())


def test_train_lenet_rejects_bad_input():
    image = ImageConfig(channels=3)
    rng = np.random.default_rng(10)
    with pytest.raises(GpdInputError, match="shape"):
        train_lenet(_images(rng, 4, 1), np.zeros(4), image)
    with pytest.raises(GpdInputError, match="0 or 1"):
        train_lenet(_images(rng, 4, 3), np.array([0, 1, 2, 0]), image)
    with pytest.raises(GpdInputError, match="optimizer"):
        TrainConfig(optimizer="rmsprop")


def test_reflections_average_the_mirror_images_and_make_the_score_symmetric():
    """A scorer with reflections scores a hand as the mean of the network's probabilities over
    its own image and its reflected frames' images (computed here by hand). With the whole group
    (closing, axis, both), a hand and each of its reflections get the same score: they are one
    physical grasp. A random network is not symmetric by itself, so the plain scores differ."""
    from test_encoding import _cylinder_candidates

    from gpd.config import Config
    from gpd.encoding.images import encode_images, reflected
    from gpd.pipeline import score_candidates

    cloud, grasps = _cylinder_candidates()
    grasps = grasps[:20]
    ck = Checkpoint(_model(seed=3), ImageConfig(), HandGeometry(), 1 / 255)
    plain = LeNetScorer(ck, threads=1)
    one = LeNetScorer(ck, threads=1, reflections=("closing",))
    group = LeNetScorer(ck, threads=1, reflections=("closing", "axis", "closing+axis"))
    cfg = Config()

    def p(g):
        return plain.score_images(encode_images(g, cloud, cfg.image))

    s_plain, images, _ = score_candidates(grasps, cloud, cfg, plain, chunk=9, keep_images=True)
    s_one, images_one, _ = score_candidates(grasps, cloud, cfg, one, chunk=9, keep_images=True)
    assert np.array_equal(images_one, images)  # the hands' own images are kept
    assert np.array_equal(s_plain.score, p(grasps))
    assert np.allclose(s_one.score, (p(grasps) + p(reflected(grasps, "closing"))) / 2, rtol=0, atol=1e-12)
    assert np.abs(s_plain.score - s_one.score).max() > 1e-4
    s_group = score_candidates(grasps, cloud, cfg, group, chunk=9)[0].score
    for name in ("closing", "axis", "closing+axis"):
        other = score_candidates(reflected(grasps, name), cloud, cfg, group, chunk=9)[0].score
        assert np.allclose(other, s_group, rtol=0, atol=1e-12)
    for bad in (("approach",), ("closing", "closing")):
        with pytest.raises(GpdInputError, match="reflections: need distinct names"):
            LeNetScorer(ck, reflections=bad)
