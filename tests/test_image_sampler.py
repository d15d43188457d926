import numpy as np
import pytest

from pyramid.samplers.image import ImageSampler, load_image


def test_point_samples_hit_texel_centres_exactly_and_clamp():
    src = np.random.default_rng(0).random((6, 8, 3)).astype(np.float32)
    s = ImageSampler(src, 8, 6)  # same size: output pixel centres are texel centres
    ii, jj = np.mgrid[0:6, 0:8]
    v = s.sample((jj + 0.5).ravel().astype(np.float32), (ii + 0.5).ravel().astype(np.float32))
    np.testing.assert_array_equal(v.reshape(6, 8, 3), src)
    edge = s.sample(np.array([-5.0, 100.0], np.float32), np.array([0.5, 0.5], np.float32))
    np.testing.assert_array_equal(edge, src[0, [0, -1]])


def test_box_truth_equals_the_mean_of_16x16_lookups():
    src = np.random.default_rng(1).random((13, 17, 3)).astype(np.float32)
    s = ImageSampler(src, 10, 7)
    truth = s.box_truth()
    yy, xx = np.mgrid[0:7, 0:10].astype(np.float64)
    acc = np.zeros((7, 10, 3))
    for a in range(16):
        for b in range(16):
            acc += s.sample((xx + b / 16).ravel().astype(np.float32),
                            (yy + a / 16).ravel().astype(np.float32)).reshape(7, 10, 3)
    np.testing.assert_allclose(truth, acc / 256, atol=2e-6)


@pytest.mark.parametrize(("ext", "fmt"), [(".png", "uint8"), (".exr", "float"), (".jpg", "uint8")])
def test_load_image_reads_what_oiio_wrote(tmp_path, ext, fmt):
    import OpenImageIO as oiio

    if ext == ".jpg":  # lossy: a smooth image survives it
        y, x = np.mgrid[0:9, 0:11]
        data = (np.stack([x / 11, y / 9, np.full_like(x, 0.5, dtype=float)], -1) * 255).astype(np.uint8)
    else:
        data = np.random.default_rng(2).random((9, 11, 3)) * (1 if fmt == "float" else 255)
        data = data.astype(np.float32 if fmt == "float" else np.uint8)
    path = tmp_path / f"img{ext}"
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(11, 9, 3, oiio.FLOAT if fmt == "float" else oiio.UINT8))
    out.write_image(data)
    out.close()
    img = load_image(path)
    assert img.shape == (9, 11, 3) and img.dtype == np.float32
    if ext == ".png":
        np.testing.assert_array_equal(img, data.astype(np.float32) / 255)
    elif ext == ".exr":
        np.testing.assert_allclose(img, data, rtol=1e-3)  # half-float EXR by default
    else:
        assert np.abs(img - data / 255).mean() < 0.02


def test_unreadable_images_raise_oserror(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(OSError, match="cannot"):
        load_image(bad)


def test_bad_source_shape():
    with pytest.raises(ValueError, match="height, width, channels"):
        ImageSampler(np.zeros((2, 2, 2, 2)), 4, 4)
