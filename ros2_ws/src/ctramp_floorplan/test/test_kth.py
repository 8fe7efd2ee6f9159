import numpy as np
import pytest
from ctramp_floorplan.grid import FREE, OBSTACLE, VOID
from ctramp_floorplan.kth import KTHFormatError, load_kth_dir, load_kth_xml
from ctramp_floorplan.stats import plan_statistics

# Two 4 m x 3 m rooms side by side sharing a wall with a 1 m door (a Portal segment), and a
# corridor below; pixels are 1 cm (PixelDistance 100 px = RealDistance 1 m).
KTH_XML = """<?xml version="1.0"?>
<floor BuildingName="TEST" FloorName="2">
  <Scale PixelDistance="100" RealDistance="1"/>
  <space name="R1.a" type="OFF">
    <contour>
      <centroid x="200" y="150"/><extent minx="0" miny="0" maxx="400" maxy="300"/>
      <linesegment x1="0" y1="0" x2="400" y2="0" type="Wall"/>
      <linesegment x1="400" y1="0" x2="400" y2="100" type="Wall"/>
      <linesegment x1="400" y1="100" x2="400" y2="200" type="Portal" target="R2"/>
      <linesegment x1="400" y1="200" x2="400" y2="300" type="Wall"/>
      <linesegment x1="400" y1="300" x2="0" y2="300" type="Wall"/>
      <linesegment x1="0" y1="300" x2="0" y2="0" type="Window"/>
    </contour>
    <portal type="DOOR" target="R2"/>
  </space>
  <space name="R2" type="OFF">
    <contour>
      <linesegment x1="400" y1="0" x2="800" y2="0" type="Wall"/>
      <linesegment x1="800" y1="0" x2="800" y2="300" type="Wall"/>
      <linesegment x1="800" y1="300" x2="400" y2="300" type="Wall"/>
      <linesegment x1="400" y1="300" x2="400" y2="200" type="Wall"/>
      <linesegment x1="400" y1="200" x2="400" y2="100" type="Portal" target="R1"/>
      <linesegment x1="400" y1="100" x2="400" y2="0" type="Wall"/>
    </contour>
  </space>
  <space name="C1" type="CORR">
    <contour>
      <linesegment x1="0" y1="300" x2="800" y2="300" type="Wall"/>
      <linesegment x1="800" y1="300" x2="800" y2="500" type="Wall"/>
      <linesegment x1="800" y1="500" x2="0" y2="500" type="Wall"/>
      <linesegment x1="0" y1="500" x2="0" y2="300" type="Wall"/>
    </contour>
  </space>
</floor>
"""


def test_loads_a_small_kth_file(tmp_path):
    path = tmp_path / "test_floor.xml"
    path.write_text(KTH_XML)
    plan = load_kth_xml(path, resolution_m=0.1, wall_thickness_m=0.1, margin_m=0.5)
    g = plan.grid
    assert plan.name == "TEST_2" and plan.space_kinds == ["room", "room", "corridor"]
    assert g.shape == (61, 91)  # 8 m x 5 m + 2 x 0.5 m margin, one cell each way for the edge
    assert (g[0] == VOID).all() and (g[:, 0] == VOID).all()
    cell = lambda m: 5 + int(round(10 * m))
    col = cell(4.0)  # the shared wall, with the door at y 1-2 m
    assert (g[cell(1.2):cell(1.8), col] == FREE).all()          # the door
    assert (g[cell(0.2):cell(0.8), col] == OBSTACLE).all()      # wall above it
    assert (g[cell(2.2):cell(2.8), col] == OBSTACLE).all()      # and below it
    assert g[cell(1.5), cell(1.0)] == FREE and g[cell(4.0), cell(4.0)] == FREE  # room, corridor
    assert (g[cell(0.5):cell(2.5), cell(0.0)] == OBSTACLE).all()  # a Window is a wall
    stats = plan_statistics(plan)
    assert stats["rooms"] == 2 and stats["corridors"] == 1
    assert 10.0 < stats["room_area_m2_mean"] < 12.5              # 4 x 3 m less walls
    assert 1.6 < stats["corridor_width_m_mean"] < 2.2            # 2 m corridor


def test_malformed_xml_names_file_and_line(tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text(KTH_XML.replace('<space name="R2" type="OFF">', '<space name="R2" type="OFF"'))
    with pytest.raises(KTHFormatError, match=r"broken\.xml: not well-formed XML at line \d+"):
        load_kth_xml(path)


def test_bad_element_is_named(tmp_path):
    path = tmp_path / "badseg.xml"
    path.write_text(KTH_XML.replace('x2="800" y2="500"', 'x2="eight" y2="500"'))
    with pytest.raises(KTHFormatError) as err:
        load_kth_xml(path)
    msg = str(err.value)
    assert "badseg.xml" in msg and "<linesegment" in msg and "'C1'" in msg and "'x2'='eight'" in msg
    path.write_text(KTH_XML.replace('<Scale PixelDistance="100" RealDistance="1"/>', ""))
    with pytest.raises(KTHFormatError, match=r"badseg\.xml: <floor .*no <Scale"):
        load_kth_xml(path)
    path.write_text(KTH_XML.replace('<linesegment x1="0" y1="300" x2="800" y2="300" type="Wall"/>',
                                    '<linesegment x1="0" x2="800" y2="300"/>'))
    with pytest.raises(KTHFormatError, match=r"attribute 'y1' is missing"):
        load_kth_xml(path)


def test_directory_loader_keeps_going_past_a_bad_file(tmp_path):
    (tmp_path / "a.xml").write_text(KTH_XML)
    (tmp_path / "b.xml").write_text("<floor><space name='x'></floor>")
    out = load_kth_dir(tmp_path)
    assert [p.name for p, _ in out] == ["a.xml", "b.xml"]
    assert not isinstance(out[0][1], Exception) and isinstance(out[1][1], KTHFormatError)
    assert np.any(out[0][1].grid == FREE)


def test_generate_stats_from_a_kth_directory_skips_bad_files(tmp_path):
    import json

    from ctramp_floorplan.generate import main
    kth = tmp_path / "kth"
    kth.mkdir()
    (kth / "a.xml").write_text(KTH_XML)
    (kth / "b.xml").write_text(KTH_XML.replace("<floor ", "<flor ").replace("</floor>", "</flor>"))
    with pytest.warns(UserWarning, match=r"b\.xml: root element <flor .*skipped"):
        assert main(["--config", "cpu", "--out", str(tmp_path / "out"), "--kth-dir", str(kth), "--stats-only"]) == 0
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["source"].startswith("kth:") and manifest["statistics_all"]["plans"] == 1
    assert manifest["statistics_all"]["rooms"] == 2
