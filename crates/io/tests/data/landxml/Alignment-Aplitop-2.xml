<?xml version="1.0"?>
<LandXML xmlns="http://www.landxml.org/schema/LandXML-1.2" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:schemaLocation="http://www.landxml.org/schema/LandXML-1.2 http://www.landxml.org/schema/LandXML-1.2/LandXML-1.2.xsd" version="1.2" date="2019-07-09" time="12:41:22">
	<Project name="Proyecto"/>
		<Units>
			<Metric areaUnit="squareMeter" linearUnit="meter" volumeUnit="cubicMeter" temperatureUnit="celsius" pressureUnit="mmHG" angularUnit="grads" directionUnit="grads"/>
		</Units>
		<Application name="MDT" version="8.0" manufacturer="Aplitop S.L" manufacturerURL="www.aplitop.com">
			<Author createdBy="Javier Nadal"/>
		</Application>
	<Project name="Align_2"/>
	<Alignments>
		<Alignment name="Alignment2" staStart="0.000" length="5651.083">
			<CoordGeom>
				<Line staStart="0.000000" length="688.338019" dir="68.57288811">
					<Start>4217495.779147 488761.497434</Start>
					<End>4217821.947066 489367.652296</End>
				</Line>
				<Spiral staStart="688.338019" radiusStart="INF" radiusEnd="1103.684807" rot="cw" spiType="clothoid" length="834.767205" tanLong="560.73834101" tanShort="282.10237312">
					<Start>4217821.947066 489367.652296</Start>
					<PI>4218087.652073 489861.442066</PI>
					<End>4218120.157764 490141.665421</End>
				</Spiral>
				<Spiral staStart="1523.105224" radiusStart="1103.684807" radiusEnd="INF" rot="cw" spiType="clothoid" length="1099.369868" tanLong="742.66791514" tanShort="375.34067532">
					<Start>4218120.157764 490141.665421</Start>
					<PI>4218163.406985 490514.506039</PI>
					<End>4217886.170092 491203.487417</End>
				</Spiral>
				<Spiral staStart="2622.475092" radiusStart="INF" radiusEnd="972.836752" rot="ccw" spiType="clothoid" length="928.816689" tanLong="626.76764300" tanShort="316.48662594">
					<Start>4217886.170092 491203.487417</Start>
					<PI>4217652.198608 491784.946810</PI>
					<End>4217682.160808 492100.011962</End>
				</Spiral>
				<Curve rot="ccw" radius="972.836752" staStart="3551.291781" length="393.903802" crvType="arc" chord="391.21852319" dirStart="93.96399838" dirEnd="68.18711976">
					<Start>4217682.160808 492100.011962</Start>
					<Center>4218650.628146 492007.912242</Center>
					<End>4217796.750946 492474.072162</End>
				</Curve>
				<Spiral staStart="3945.195583" radiusStart="972.836752" radiusEnd="1387.185105" rot="ccw" spiType="clothoid" length="646.649134" tanLong="431.32217437" tanShort="215.75222737">
					<Start>4217796.750946 492474.072162</Start>
					<PI>4217946.803060 492748.926506</PI>
					<End>4218254.045910 492919.034572</End>
				</Spiral>
				<Curve rot="ccw" radius="1387.185105" staStart="4591.844717" length="497.872283" crvType="arc" chord="495.20387793" dirStart="32.19060388" dirEnd="9.34180200">
					<Start>4218254.045910 492919.034572</Start>
					<Center>4218925.963301 491705.442423</Center>
					<End>4218723.137000 493077.718000</End>
				</Curve>
				<Spiral staStart="5089.717000" radiusStart="1387.185105" radiusEnd="INF" rot="ccw" spiType="clothoid" length="461.366000" tanLong="308.02405963" tanShort="154.19486354">
					<Start>4218723.137000 493077.718000</Start>
					<PI>4218875.671750 493100.263106</PI>
					<End>4219183.640000 493094.240000</End>
				</Spiral>
				<Line staStart="5551.083000" length="100.000000" dir="398.75508600">
					<Start>4219183.640000 493094.240000</Start>
					<End>4219283.620881 493092.284618</End>
				</Line>
			</CoordGeom>
		</Alignment>
	</Alignments>
</LandXML>
