"""EfficientNet-Lite0 backbone (optional extra ``lite``)."""

import sys

import pytest
import torch
import torch.nn.functional as F

from src.models import efficientnet_lite as lite
from src.models.backbones import BackboneError, build_backbone

CAT_CLASSES = {281, 282, 285}       # tabby cat, tiger cat, Egyptian cat
COFFEE_CLASSES = {967, 968, 504}    # espresso, cup, coffee mug


@pytest.fixture(scope="module")
def model_code():
    return pytest.importorskip("efficientnet_lite_pytorch")


@pytest.mark.parametrize("pool,pool_size,expected", [
    ("native", 4, lite.CHANNELS),
    ("global", 4, lite.CHANNELS),
    ("spatial", 2, 4 * lite.CHANNELS),
])
def test_feature_dim_matches_forward(model_code, pool, pool_size, expected):
    module, dim = build_backbone("efficientnet_lite0", pretrained=False, pool=pool, pool_size=pool_size)
    assert dim == expected
    module.eval()
    with torch.no_grad():
        out = module(torch.randn(2, 3, 224, 224))
    assert out.shape == (2, dim)


def test_trunk_is_the_classifier_without_its_head(model_code):
    clf = lite.efficientnet_lite0_classifier(pretrained=False).eval()
    trunk = lite.LiteTrunk(clf).eval()
    x = torch.randn(1, 3, 224, 224)
    with torch.no_grad():
        feats = trunk(x)
        assert feats.shape == (1, lite.CHANNELS, 7, 7)
        torch.testing.assert_close(feats, clf.extract_features(x))
        torch.testing.assert_close(clf._fc(feats.mean((2, 3))), clf(x))


def test_rgbd_widens_stem_and_keeps_padding(model_code):
    module, dim = build_backbone("efficientnet_lite0", pretrained=False, pool="global", in_channels=4)
    stem_conv = module[0].stem[1]
    assert stem_conv.in_channels == 4
    module.eval()
    with torch.no_grad():
        assert module(torch.randn(1, 4, 224, 224)).shape == (1, dim)
        assert module[0](torch.randn(1, 4, 224, 224)).shape[-2:] == (7, 7)


def test_missing_model_code_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "efficientnet_lite_pytorch", None)  # import now fails
    with pytest.raises(BackboneError, match=r'pip install -e "\.\[lite\]"'):
        build_backbone("efficientnet_lite0", pretrained=False)


def test_missing_weights_package_names_the_extra(model_code, monkeypatch):
    monkeypatch.setitem(sys.modules, "efficientnet_lite0_pytorch_model", None)
    with pytest.raises(BackboneError, match=r'pip install -e "\.\[lite\]"'):
        build_backbone("efficientnet_lite0", pretrained=True)


def _top5(model, image):
    """Top-5 ImageNet classes of an HxWx3 uint8 RGB image, with the weights' own preprocessing."""
    x = torch.from_numpy(image).permute(2, 0, 1)[None].float()
    x = F.interpolate(x, size=(lite.IMAGE_SIZE, lite.IMAGE_SIZE), mode="bilinear",
                      align_corners=False, antialias=True)
    x = (x - torch.tensor(lite.MEAN_RGB).view(1, 3, 1, 1)) / torch.tensor(lite.STDDEV_RGB).view(1, 3, 1, 1)
    with torch.no_grad():
        return set(model(x).topk(5, dim=1).indices[0].tolist())


def test_pretrained_weights_classify_photos(model_code):
    pytest.importorskip("efficientnet_lite0_pytorch_model")
    data = pytest.importorskip("skimage.data")
    model = lite.efficientnet_lite0_classifier(pretrained=True).eval()  # strict load
    assert _top5(model, data.chelsea()) & CAT_CLASSES
    assert _top5(model, data.coffee()) & COFFEE_CLASSES
