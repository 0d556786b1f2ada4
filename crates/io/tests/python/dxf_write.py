"""Writes the DXF section profiles of crates/io/tests/dxf_profile.rs with ezdxf (PyPI), a
DXF writer nobody here wrote, so the reader is checked against files it did not make.

    python3 dxf_write.py OUT_DIR

Every profile is the same semicircular arch: floor width W = 4.2 m, wall height H = 2.6 m,
roof a half circle of radius W / 2 (area W*H + pi*W^2/8), in the drawing's X (section y)
and Y (section z), floor centre at the origin unless said otherwise.
"""

import random
import sys
from pathlib import Path

import ezdxf
from ezdxf import units

W, H = 4.2, 2.6
OUT = Path(sys.argv[1])
OUT.mkdir(parents=True, exist_ok=True)


def new(insunits, version="R2010"):
    doc = ezdxf.new(version)
    # None: no units (ezdxf's own default would be metres); R12 has no $INSUNITS.
    if version != "R12":
        doc.header["$INSUNITS"] = 0 if insunits is None else insunits
    doc.layers.add("SECTION")
    doc.layers.add("FRAME")
    return doc, doc.modelspace()


def arch_xyb(scale, dx=0.0, dy=0.0):
    """(x, y, bulge) of the arch, counter-clockwise from the floor's left corner."""
    w, h = W / scale, H / scale
    return [
        (dx - w / 2, dy, 0.0),
        (dx + w / 2, dy, 0.0),
        (dx + w / 2, dy + h, 1.0),  # half circle to the left, over the roof
        (dx - w / 2, dy + h, 0.0),
    ]


def decoys(msp, scale):
    """What a survey drawing has beside the outline: a frame on another layer, a label
    and a dimension-like line pair on the section layer's neighbours."""
    s = 1.0 / scale
    msp.add_lwpolyline(
        [(-4 * s, -1 * s), (4 * s, -1 * s), (4 * s, 6 * s), (-4 * s, 6 * s)],
        close=True,
        dxfattribs={"layer": "FRAME"},
    )
    msp.add_text("ROADWAY 3-1 SECTION", dxfattribs={"layer": "SECTION", "height": 0.2 * s})


def lwpolyline(name, insunits, scale, dx=0.0, dy=0.0, fmt="asc"):
    doc, msp = new(insunits)
    decoys(msp, scale)
    msp.add_lwpolyline(
        arch_xyb(scale, dx, dy), format="xyb", close=True, dxfattribs={"layer": "SECTION"}
    )
    if fmt == "bin":
        doc.saveas(OUT / name, fmt="bin")
    else:
        doc.saveas(OUT / name)


# LWPOLYLINE with a bulge, in millimetres (the survey office's usual unit).
lwpolyline("arch_lw_mm.dxf", units.MM, 0.001)
# The same at survey coordinates (for `place = true`).
lwpolyline("arch_lw_mm_offset.dxf", units.MM, 0.001, dx=38_456_123.0, dy=4_120_777.0)
# Inches and feet.
lwpolyline("arch_lw_in.dxf", units.IN, 0.0254)
lwpolyline("arch_lw_ft.dxf", units.FT, 0.3048)
# Binary DXF.
lwpolyline("arch_lw_bin.dxf", units.M, 1.0, fmt="bin")

# LWPOLYLINE closed by repeating its first vertex instead of the closed flag (metres).
doc, msp = new(units.M)
pts = arch_xyb(1.0)
msp.add_lwpolyline(pts + [pts[0]], format="xyb", close=False, dxfattribs={"layer": "SECTION"})
doc.saveas(OUT / "arch_lw_repeat.dxf")

# Old-style POLYLINE with VERTEX entities and bulges, in centimetres.
doc, msp = new(units.CM)
decoys(msp, 0.01)
pl = msp.add_polyline2d(
    [(x, y) for x, y, _ in arch_xyb(0.01)], close=True, dxfattribs={"layer": "SECTION"}
)
for v, (_, _, b) in zip(pl.vertices, arch_xyb(0.01)):
    v.dxf.bulge = b
doc.saveas(OUT / "arch_polyline_cm.dxf")

# The same POLYLINE in an R12 file (no $INSUNITS: taken as metres), drawn clockwise.
doc, msp = new(None, version="R12")
cw = [(x, y) for x, y, _ in arch_xyb(1.0)][::-1]  # (-r, H), (r, H), (r, 0), (-r, 0)
pl = msp.add_polyline2d(cw, close=True, dxfattribs={"layer": "SECTION"})
pl.vertices[0].dxf.bulge = -1.0  # the roof, clockwise from the left wall's top
doc.saveas(OUT / "arch_polyline_r12.dxf")

# The same outline as LINE and ARC entities, split into more pieces than needed (the roof
# as two arcs, the floor as two lines), in a random order and with random directions,
# on a layer spelled in another case.
rng = random.Random(18)
doc, msp = new(units.M)
r = W / 2
pieces = [
    ("line", (-r, 0.0), (0.0, 0.0)),
    ("line", (0.0, 0.0), (r, 0.0)),
    ("line", (r, 0.0), (r, H)),
    ("arc", 0.0, 90.0),
    ("arc", 90.0, 180.0),
    ("line", (-r, H), (-r, 0.0)),
]
rng.shuffle(pieces)
for p in pieces:
    if p[0] == "line":
        a, b = p[1], p[2]
        if rng.random() < 0.5:
            a, b = b, a
        msp.add_line(a, b, dxfattribs={"layer": "section"})
    else:
        # An ARC is counter-clockwise from start to end angle: its direction is fixed.
        msp.add_arc((0.0, H), r, p[1], p[2], dxfattribs={"layer": "section"})
decoys(msp, 1.0)
doc.saveas(OUT / "arch_chain.dxf")
(OUT / "arch_chain_order.txt").write_text(
    "\n".join(f"{p[0]} {p[1]} {p[2]}" for p in pieces) + "\n"
)

# A chain mixing an open LWPOLYLINE (floor and walls, the right wall drawn downwards)
# with an ARC roof, no $INSUNITS (unitless), in metres.
doc, msp = new(None, version="R2000")
msp.add_lwpolyline([(r, H), (r, 0.0), (-r, 0.0), (-r, H)], dxfattribs={"layer": "SECTION"})
msp.add_arc((0.0, H), r, 0.0, 180.0, dxfattribs={"layer": "SECTION"})
doc.saveas(OUT / "arch_mixed_unitless.dxf")

# The same chain 5 m to the right, its roof ARC with extrusion direction (0, 0, -1): its
# centre is given in its own coordinate system, whose X is the drawing's -X.
doc, msp = new(units.M)
msp.add_line((5 - r, 0.0), (5 + r, 0.0), dxfattribs={"layer": "SECTION"})
msp.add_line((5 + r, 0.0), (5 + r, H), dxfattribs={"layer": "SECTION"})
msp.add_line((5 - r, H), (5 - r, 0.0), dxfattribs={"layer": "SECTION"})
msp.add_arc(
    (-5.0, H), r, 0.0, 180.0, dxfattribs={"layer": "SECTION", "extrusion": (0, 0, -1)}
)
doc.saveas(OUT / "arch_chain_ocs.dxf")

# Bad: a branch, a third line leaving the right wall's top, where the roof starts.
doc, msp = new(units.M)
msp.add_lwpolyline([(r, H), (r, 0.0), (-r, 0.0), (-r, H)], dxfattribs={"layer": "SECTION"})
msp.add_arc((0.0, H), r, 0.0, 180.0, dxfattribs={"layer": "SECTION"})
msp.add_line((r, H), (r + 1.0, H), dxfattribs={"layer": "SECTION"})
doc.saveas(OUT / "bad_branch.dxf")

# Bad: no closed outline on the layer (an open U and a label).
doc, msp = new(units.M)
msp.add_lwpolyline([(-r, H), (-r, 0.0), (r, 0.0), (r, H)], dxfattribs={"layer": "SECTION"})
msp.add_text("U", dxfattribs={"layer": "SECTION"})
msp.add_lwpolyline(arch_xyb(1.0), format="xyb", close=True, dxfattribs={"layer": "FRAME"})
doc.saveas(OUT / "bad_open.dxf")

# Bad: the outline inside a block, inserted on the layer.
doc, msp = new(units.M)
blk = doc.blocks.new(name="ARCH")
blk.add_lwpolyline(arch_xyb(1.0), format="xyb", close=True)
msp.add_blockref("ARCH", (0.0, 0.0), dxfattribs={"layer": "SECTION"})
doc.saveas(OUT / "bad_block.dxf")

# Bad: a 5 mm gap between the left wall's top and the roof arc.
doc, msp = new(units.M)
msp.add_line((-r, 0.0), (r, 0.0), dxfattribs={"layer": "SECTION"})
msp.add_line((r, 0.0), (r, H), dxfattribs={"layer": "SECTION"})
msp.add_arc((0.0, H), r, 0.0, 180.0, dxfattribs={"layer": "SECTION"})
msp.add_line((-r, H - 0.005), (-r, 0.0), dxfattribs={"layer": "SECTION"})
doc.saveas(OUT / "bad_gap.dxf")

# Bad: two closed outlines on the layer (the excavation and the lining inside it).
doc, msp = new(units.M)
msp.add_lwpolyline(arch_xyb(1.0), format="xyb", close=True, dxfattribs={"layer": "SECTION"})
msp.add_lwpolyline(
    [(x * 0.9, y * 0.9, b) for x, y, b in arch_xyb(1.0)],
    format="xyb",
    close=True,
    dxfattribs={"layer": "SECTION"},
)
doc.saveas(OUT / "bad_two.dxf")

# Bad: a spline on the layer (not a curve the outline can hold).
doc, msp = new(units.M)
msp.add_lwpolyline(arch_xyb(1.0), format="xyb", close=True, dxfattribs={"layer": "SECTION"})
msp.add_spline([(-r, 0.0), (0.0, 1.0), (r, 0.0)], dxfattribs={"layer": "SECTION"})
doc.saveas(OUT / "bad_spline.dxf")

# A layer named in Chinese, before R2007: ezdxf's default escapes it as \U+65AD\U+9762,
# and a drawing in the GBK code page ($DWGCODEPAGE ANSI_936, as Chinese AutoCAD writes
# R2000-R2004 files) holds the GBK bytes.
for name, encoding in [("arch_cjk_escaped.dxf", None), ("arch_cjk_gbk.dxf", "gbk")]:
    doc, msp = new(units.MM, version="R2000")
    if encoding:
        doc.encoding = encoding
    doc.layers.add("断面")
    msp.add_lwpolyline(
        arch_xyb(0.001), format="xyb", close=True, dxfattribs={"layer": "断面"}
    )
    doc.saveas(OUT / name)

print("written", len(list(OUT.glob("*.dxf"))), "files to", OUT)
