<?xml version="1.0" encoding="UTF-8"?>
<LandXML xmlns="http://www.landxml.org/schema/LandXML-1.2" version="1.2">
  <Units><Metric linearUnit="meter" areaUnit="squareMeter" volumeUnit="cubicMeter"/></Units>
  <Alignments name="roadways">
    <Alignment name="haulage-2" staStart="1000.0000000000000" length="100.00000000000000">
      <CoordGeom>
        <Line length="20.000000000000000"><Start>5000.0000000000000 2000.0000000000000</Start><End>5010.0000000000000 2017.3205080756888</End></Line>
        <Spiral length="15.000000000000000" radiusStart="INF" radiusEnd="30.000000000000000" rot="ccw" spiType="clothoid"><Start>5010.0000000000000 2017.3205080756888</Start><PI>5015.0164676035287 2026.0092848395238</PI><End>5018.5309690619687 2029.6077184727040</End></Spiral>
        <Curve rot="ccw" crvType="arc" radius="30.000000000000000" length="20.000000000000000"><Start>5018.5309690619687 2029.6077184727040</Start><Center>5039.9929928104625 2008.6462887357063</Center><End>5036.0881769345563 2038.3910767325180</End></Curve>
        <Spiral length="15.000000000000000" radiusStart="30.000000000000000" radiusEnd="INF" rot="ccw" spiType="clothoid"><Start>5036.0881769345563 2038.3910767325180</Start><PI>5041.0753415558355 2039.0457783088417</PI><End>5051.0367624954007 2037.8500016851348</End></Spiral>
        <Line length="30.000000000000000"><Start>5051.0367624954007 2037.8500016851348</Start><End>5080.8229239745204 2034.2744479741956</End></Line>
      </CoordGeom>
      <StaEquation staInternal="1060.0000000000000" staBack="1060.0000000000000" staAhead="1055.0000000000000"/>
      <Profile name="design">
        <ProfAlign name="floor">
          <PVI>1000.0000000000000 100.00000000000000</PVI>
          <ParaCurve length="40.000000000000000">1050.0000000000000 101.50000000000000</ParaCurve>
          <PVI>1100.0000000000000 100.50000000000000</PVI>
        </ProfAlign>
      </Profile>
    </Alignment>
  </Alignments>
</LandXML>
