<?xml version="1.0" encoding="UTF-8"?>
<LandXML xmlns="http://www.landxml.org/schema/LandXML-1.2" version="1.2">
  <Units><Imperial linearUnit="foot" areaUnit="squareFoot" volumeUnit="cubicYard"/></Units>
  <Alignments name="roadways">
    <Alignment name="haulage-2" staStart="3280.8398950131234" length="328.08398950131234">
      <CoordGeom>
        <Line length="65.616797900262467"><Start>16404.199475065617 6561.6797900262467</Start><End>16437.007874015748 6618.5056039228634</End></Line>
        <Spiral length="49.212598425196850" radiusStart="INF" radiusEnd="98.425196850393701" rot="ccw" spiType="clothoid"><Start>16437.007874015748 6618.5056039228634</Start><PI>16453.466101061446 6647.0120893685165</PI><End>16464.996617657378 6658.8179739918110</End></Spiral>
        <Curve rot="ccw" crvType="arc" radius="98.425196850393701" length="65.616797900262467"><Start>16464.996617657378 6658.8179739918110</Start><Center>16535.410081399155 6590.0468790541546</Center><End>16522.599005690802 6687.6347661828018</End></Curve>
        <Spiral length="49.212598425196850" radiusStart="98.425196850393701" radiusEnd="INF" rot="ccw" spiType="clothoid"><Start>16522.599005690802 6687.6347661828018</Start><PI>16538.961094343292 6689.7827372337327</PI><End>16571.642921572837 6685.8595855811510</End></Spiral>
        <Line length="98.425196850393701"><Start>16571.642921572837 6685.8595855811510</Start><End>16669.366548472836 6674.1287663195395</End></Line>
      </CoordGeom>
      <StaEquation staInternal="3477.6902887139108" staBack="3477.6902887139108" staAhead="3461.2860892388451"/>
      <Profile name="design">
        <ProfAlign name="floor">
          <PVI>3280.8398950131234 328.08398950131234</PVI>
          <ParaCurve length="131.23359580052493">3444.8818897637795 333.00524934383202</ParaCurve>
          <PVI>3608.9238845144357 329.72440944881890</PVI>
        </ProfAlign>
      </Profile>
    </Alignment>
  </Alignments>
</LandXML>
