"""Writes the synthetic LandXML roadway of crates/io/tests/landxml.rs, independently of
cutmap: the clothoid ends by mpmath quadrature at 40 digits (Fresnel integrals of the
quadratic heading), arcs and PIs by plane geometry.

Line 20 m - clothoid 15 m (INF to R 30 m, left) - arc 20 m (R 30 m) - clothoid 15 m
(R 30 m to INF) - line 30 m; from N 5000, E 2000 heading 30 deg north of east; profile
PVI 1000 / 100.0, ParaCurve 40 m at 1050 / 101.5, PVI 1100 / 100.5; staStart 1000 and an
equation at internal station 1060 (back 1060, ahead 1055).

    python3 landxml_synthetic.py meter > synthetic_m.xml
    python3 landxml_synthetic.py foot  > synthetic_ft.xml   (the same roadway in feet)
"""
import sys
import mpmath as mp

mp.mp.dps = 40
unit = sys.argv[1] if len(sys.argv) > 1 else "meter"
scale = mp.mpf(1) if unit == "meter" else 1 / mp.mpf("0.3048")
R = mp.mpf(30)
k = 1 / R
plan = [("line", 20, 0, 0), ("spiral", 15, 0, k), ("arc", 20, k, k), ("spiral", 15, k, 0), ("line", 30, 0, 0)]

x, y, psi = mp.mpf(2000), mp.mpf(5000), mp.pi / 6  # easting, northing, heading from east


def f(v):
    return mp.nstr(v * scale, 17, strip_zeros=False, min_fixed=-1, max_fixed=20)


def ne(px, py):
    return "%s %s" % (f(py), f(px))


out = []
for kind, l, k0, k1 in plan:
    l = mp.mpf(l)
    kd = (k1 - k0) / l
    ex = mp.quad(lambda v: mp.cos(psi + k0 * v + kd * v * v / 2), [0, l])
    ey = mp.quad(lambda v: mp.sin(psi + k0 * v + kd * v * v / 2), [0, l])
    x1, y1, psi1 = x + ex, y + ey, psi + k0 * l + kd * l * l / 2
    if kind == "line":
        out.append('<Line length="%s"><Start>%s</Start><End>%s</End></Line>' % (f(l), ne(x, y), ne(x1, y1)))
    elif kind == "arc":
        cx, cy = x - R * mp.sin(psi), y + R * mp.cos(psi)
        out.append('<Curve rot="ccw" crvType="arc" radius="%s" length="%s"><Start>%s</Start><Center>%s</Center><End>%s</End></Curve>'
                   % (f(R), f(l), ne(x, y), ne(cx, cy), ne(x1, y1)))
    else:
        # PI: where the start and end tangents meet.
        d0 = (mp.cos(psi), mp.sin(psi))
        d1 = (mp.cos(psi1), mp.sin(psi1))
        det = d0[0] * d1[1] - d0[1] * d1[0]
        t = ((x1 - x) * d1[1] - (y1 - y) * d1[0]) / det
        pix, piy = x + t * d0[0], y + t * d0[1]
        rs = "INF" if k0 == 0 else f(1 / k0)
        re = "INF" if k1 == 0 else f(1 / k1)
        out.append('<Spiral length="%s" radiusStart="%s" radiusEnd="%s" rot="ccw" spiType="clothoid"><Start>%s</Start><PI>%s</PI><End>%s</End></Spiral>'
                   % (f(l), rs, re, ne(x, y), ne(pix, piy), ne(x1, y1)))
    x, y, psi = x1, y1, psi1

units = ('<Metric linearUnit="meter" areaUnit="squareMeter" volumeUnit="cubicMeter"/>' if unit == "meter"
         else '<Imperial linearUnit="foot" areaUnit="squareFoot" volumeUnit="cubicYard"/>')
s = lambda v: f(mp.mpf(v))
print('<?xml version="1.0" encoding="UTF-8"?>')
print('<LandXML xmlns="http://www.landxml.org/schema/LandXML-1.2" version="1.2">')
print('  <Units>%s</Units>' % units)
print('  <Alignments name="roadways">')
print('    <Alignment name="haulage-2" staStart="%s" length="%s">' % (s(1000), s(100)))
print('      <CoordGeom>')
for o in out:
    print('        ' + o)
print('      </CoordGeom>')
print('      <StaEquation staInternal="%s" staBack="%s" staAhead="%s"/>' % (s(1060), s(1060), s(1055)))
print('      <Profile name="design">')
print('        <ProfAlign name="floor">')
print('          <PVI>%s %s</PVI>' % (s(1000), s("100.0")))
print('          <ParaCurve length="%s">%s %s</ParaCurve>' % (s(40), s(1050), s("101.5")))
print('          <PVI>%s %s</PVI>' % (s(1100), s("100.5")))
print('        </ProfAlign>')
print('      </Profile>')
print('    </Alignment>')
print('  </Alignments>')
print('</LandXML>')
