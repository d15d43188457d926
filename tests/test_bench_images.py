"""The still-image benchmark end to end, small: the JSON it promises and the report's files."""

import json

import numpy as np

from pyramid.cli import main


def test_bench_images_json(tmp_path):
    out = tmp_path / "b.json"
    assert main(["bench", "images", "--limit", "2", "--size", "256x192", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["bench"] == "images" and d["config_name"] == "default" and d["gl_renderer"]
    assert [i["name"] for i in d["images"]] == ["photographs/astronaut", "photographs/chelsea"]
    for img in d["images"]:
        assert abs(img["spp"] - 0.33) <= 1e-3 and 0 < img["error"] < 20 and 0 < img["ssim"] <= 1
        assert img["psnr"] > 15 and 0 <= img["flip"] < 1
    for row in d["rows"]:
        assert row["ms"] > 0 and row["naive_ms"] > 0 and row["speedup"] > 0
    assert d["mean_error"] == np.mean([i["error"] for i in d["images"]])


def test_bench_images_report_from_a_folder(tmp_path):
    import OpenImageIO as oiio

    rng = np.random.default_rng(3)
    for group in ("real", "synthetic"):
        (tmp_path / "set" / group).mkdir(parents=True)
        y, x = np.mgrid[0:60, 0:80]
        img = np.stack([np.sin(x / (5 + rng.random() * 5)) * 0.5 + 0.5, y / 60, x / 80], -1)
        path = tmp_path / "set" / group / f"{group}.png"
        o = oiio.ImageOutput.create(str(path))
        o.open(str(path), oiio.ImageSpec(80, 60, 3, oiio.UINT8))
        o.write_image((img * 255).astype(np.uint8))
        o.close()
    rep = tmp_path / "rep"
    js = tmp_path / "r.json"
    assert main(["bench", "images", "--images", str(tmp_path / "set"), "--size", "96x64", "--report", str(rep),
                 "--json", str(js)]) == 0
    d = json.loads(js.read_text())
    assert {i["name"] for i in d["images"]} == {"real/real.png", "synthetic/synthetic.png"}
    assert set(d["group_errors"]) == {"real", "synthetic"} and d["paper_mean_error"] > 0
    text = (rep / "report.md").read_text()
    for heading in ("Ablation", "Table 1", "Table 2", "Baselines", "Figure 7", "Figure 8"):
        assert heading in text
    assert (rep / "figure7.png").stat().st_size > 1000 and list(rep.glob("figure8_*.png"))
    assert (rep / "study.csv").read_text().count("\n") > 40
