"""Shared output helpers of the benchmarks and the render command (bench/common.py)."""

import numpy as np
import OpenImageIO as oiio
import pytest

from pyramid.bench.common import write_png


@pytest.mark.parametrize("channels", [None, 1, 3, 4])
def test_write_png_round_trips_non_square_images(tmp_path, channels):
    # Non-square, so a swapped width and height or a wrong row stride cannot go unnoticed; a 2-D array is
    # what the render command writes for mask.png.
    rng = np.random.default_rng(7)
    shape = (5, 9) if channels is None else (5, 9, channels)
    pixels = rng.integers(0, 256, size=shape, dtype=np.uint8)
    path = tmp_path / "img.png"
    write_png(path, pixels)
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # the PNG's own values, not premultiplied on reading
    buf = oiio.ImageBuf(str(path), 0, 0, config)  # (4 channels: colours with any alpha come back as written)
    spec = buf.spec()
    assert (spec.width, spec.height, spec.nchannels) == (9, 5, channels or 1)
    np.testing.assert_array_equal(buf.get_pixels(oiio.UINT8).reshape(shape), pixels)
    assert [f.name for f in tmp_path.iterdir()] == ["img.png"]  # no scratch file left beside it


def test_write_png_refuses_what_it_cannot_write_and_leaves_no_file(tmp_path):
    with pytest.raises(ValueError, match="uint8"):
        write_png(tmp_path / "a.png", np.zeros((4, 4), np.float32))
    with pytest.raises(ValueError, match=r"\(h, w\)"):
        write_png(tmp_path / "b.png", np.zeros(4, np.uint8))
    assert not list(tmp_path.iterdir())


def test_render_products_write_straight_colours_from_a_premultiplied_combined_pass(tmp_path):
    # Film transparent: Combined is premultiplied. image.png holds the straight colour (sRGB of rgb / alpha)
    # and the alpha; mask.png and levels.png are the passes, pixel for pixel.
    from pyramid.commands.render import LEVEL_COLOURS, write_products
    from pyramid.core.colour import srgb8

    h, w = 3, 5
    colour = np.array([0.8, 0.2, 0.05], np.float32)
    alpha = np.linspace(0, 1, w, dtype=np.float32)[None, :, None].repeat(h, 0)
    combined = np.concatenate([colour * alpha, alpha], axis=2)
    levels = np.arange(h * w, dtype=np.float32).reshape(h, w, 1) % 3
    mask = (levels == 2).astype(np.float32)
    main = {"Combined": combined, "Pyramid Level": levels, "Sample Mask": mask,
            "_meta": {"Pyramid spp": "0.5", "Pyramid ms": "1.0", "Pyramid triangles": "0"}}
    summary = write_products(main, None, [], tmp_path, scene="synthetic")
    assert summary["resolution"] == [w, h] and summary["spp"] == 0.5
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    image = np.asarray(oiio.ImageBuf(str(tmp_path / "image.png"), 0, 0, config).get_pixels(oiio.UINT8))
    np.testing.assert_array_equal(image[..., 3], np.rint(alpha[..., 0] * 255))
    seen = image[:, 1:, :3].reshape(-1, 3)  # every pixel with alpha > 0 shows the full colour
    np.testing.assert_array_equal(seen, np.broadcast_to(srgb8(colour[None])[0], seen.shape))
    np.testing.assert_array_equal(image[:, 0, :3], 0)
    got_mask = np.asarray(oiio.ImageBuf(str(tmp_path / "mask.png")).get_pixels(oiio.UINT8))[..., 0]
    np.testing.assert_array_equal(got_mask, np.where(mask[..., 0] > 0.5, 255, 0))
    got_levels = np.asarray(oiio.ImageBuf(str(tmp_path / "levels.png")).get_pixels(oiio.UINT8))
    np.testing.assert_array_equal(got_levels, LEVEL_COLOURS[levels[..., 0].astype(int)])


def test_unorm8_rounds_to_nearest_and_takes_nan_and_out_of_range_values():
    from pyramid.core.colour import srgb8, unorm8

    v = np.array([np.nan, -1.0, 0.0, 0.5 / 255 - 1e-6, 0.5 / 255 + 1e-6, 0.5, 1.0, 7.0, np.inf], np.float32)
    np.testing.assert_array_equal(unorm8(v), [0, 0, 0, 0, 1, 128, 255, 255, 255])
    assert unorm8(v.astype(np.float64)).dtype == np.uint8
    np.testing.assert_array_equal(unorm8(np.array([0, 1, 3])), [0, 255, 255])  # integers: as 0 and 1 and above
    # sRGB: 0.0031308 (the linear segment's end) encodes to 0.04045 -> 10.3 -> 10; 0.5 -> 0.7354 -> 188
    np.testing.assert_array_equal(srgb8(np.array([0.0031308, 0.5, 1.0], np.float32)), [10, 188, 255])
