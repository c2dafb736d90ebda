<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-20T03:09:39.978715+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="/work/main/hiril/sumo_scenarios/city/arterial.nod.xml"/>
        <edge-files value="/work/main/hiril/sumo_scenarios/city/arterial.edg.xml"/>
        <connection-files value="/work/main/hiril/sumo_scenarios/city/arterial.con.xml"/>
    </input>

    <output>
        <output-file value="/work/main/hiril/sumo_scenarios/city/arterial.net.xml"/>
    </output>

    <processing>
        <offset.disable-normalization value="true"/>
    </processing>

    <tls_building>
        <tls.default-type value="static"/>
    </tls_building>

    <junctions>
        <no-turnarounds value="true"/>
    </junctions>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="0.00,-150.00,700.00,150.00" origBoundary="0.00,-150.00,700.00,150.00" projParameter="!"/>

    <edge id=":A_0" function="internal">
        <lane id=":A_0_0" index="0" speed="6.51" length="9.03" width="3.20" shape="148.40,10.40 148.05,7.95 147.00,6.20 145.25,5.15 142.80,4.80"/>
    </edge>
    <edge id=":A_1" function="internal">
        <lane id=":A_1_0" index="0" speed="13.89" length="24.00" width="3.20" shape="148.40,10.40 148.40,-13.60"/>
    </edge>
    <edge id=":A_2" function="internal">
        <lane id=":A_2_0" index="0" speed="8.67" length="5.56" width="3.20" shape="148.40,10.40 148.95,5.15 149.06,4.89"/>
    </edge>
    <edge id=":A_15" function="internal">
        <lane id=":A_15_0" index="0" speed="8.67" length="11.29" width="3.20" shape="149.06,4.89 150.60,1.40 153.35,-0.85 157.20,-1.60"/>
    </edge>
    <edge id=":A_3" function="internal">
        <lane id=":A_3_0" index="0" speed="6.51" length="9.03" width="3.20" shape="157.20,4.80 154.75,5.15 153.00,6.20 151.95,7.95 151.60,10.40"/>
    </edge>
    <edge id=":A_4" function="internal">
        <lane id=":A_4_0" index="0" speed="13.89" length="14.40" width="3.20" shape="157.20,4.80 142.80,4.80"/>
        <lane id=":A_4_1" index="1" speed="13.89" length="14.40" width="3.20" shape="157.20,1.60 142.80,1.60"/>
    </edge>
    <edge id=":A_6" function="internal">
        <lane id=":A_6_0" index="0" speed="9.32" length="3.03" width="3.20" shape="157.20,1.60 154.26,0.87"/>
    </edge>
    <edge id=":A_16" function="internal">
        <lane id=":A_16_0" index="0" speed="9.32" length="16.60" width="3.20" shape="154.26,0.87 153.35,0.65 150.60,-2.20 148.95,-6.95 148.40,-13.60"/>
    </edge>
    <edge id=":A_7" function="internal">
        <lane id=":A_7_0" index="0" speed="6.51" length="9.03" width="3.20" shape="151.60,-13.60 151.95,-11.15 153.00,-9.40 154.75,-8.35 157.20,-8.00"/>
    </edge>
    <edge id=":A_8" function="internal">
        <lane id=":A_8_0" index="0" speed="13.89" length="24.00" width="3.20" shape="151.60,-13.60 151.60,10.40"/>
    </edge>
    <edge id=":A_9" function="internal">
        <lane id=":A_9_0" index="0" speed="9.32" length="7.05" width="3.20" shape="151.60,-13.60 151.05,-6.95 150.92,-6.59"/>
    </edge>
    <edge id=":A_17" function="internal">
        <lane id=":A_17_0" index="0" speed="9.32" length="12.57" width="3.20" shape="150.92,-6.59 149.40,-2.20 146.65,0.65 142.80,1.60"/>
    </edge>
    <edge id=":A_10" function="internal">
        <lane id=":A_10_0" index="0" speed="6.51" length="9.03" width="3.20" shape="142.80,-8.00 145.25,-8.35 147.00,-9.40 148.05,-11.15 148.40,-13.60"/>
    </edge>
    <edge id=":A_11" function="internal">
        <lane id=":A_11_0" index="0" speed="13.89" length="14.40" width="3.20" shape="142.80,-8.00 157.20,-8.00"/>
        <lane id=":A_11_1" index="1" speed="13.89" length="14.40" width="3.20" shape="142.80,-4.80 157.20,-4.80"/>
        <lane id=":A_11_2" index="2" speed="13.89" length="14.40" width="3.20" shape="142.80,-1.60 157.20,-1.60"/>
    </edge>
    <edge id=":A_14" function="internal">
        <lane id=":A_14_0" index="0" speed="8.67" length="3.71" width="3.20" shape="142.80,-1.60 146.44,-0.89"/>
    </edge>
    <edge id=":A_18" function="internal">
        <lane id=":A_18_0" index="0" speed="8.67" length="13.14" width="3.20" shape="146.44,-0.89 146.65,-0.85 149.40,1.40 151.05,5.15 151.60,10.40"/>
    </edge>
    <edge id=":B_0" function="internal">
        <lane id=":B_0_0" index="0" speed="13.89" length="8.00" width="3.20" shape="304.00,4.80 296.00,4.80"/>
        <lane id=":B_0_1" index="1" speed="13.89" length="8.00" width="3.20" shape="304.00,1.60 296.00,1.60"/>
    </edge>
    <edge id=":B_2" function="internal">
        <lane id=":B_2_0" index="0" speed="13.89" length="8.00" width="3.20" shape="296.00,-4.80 304.00,-4.80"/>
        <lane id=":B_2_1" index="1" speed="13.89" length="8.00" width="3.20" shape="296.00,-1.60 304.00,-1.60"/>
    </edge>
    <edge id=":C_0" function="internal">
        <lane id=":C_0_0" index="0" speed="13.89" length="3.97" width="3.20" shape="412.87,4.80 408.90,4.80"/>
        <lane id=":C_0_1" index="1" speed="13.89" length="3.97" width="3.20" shape="412.87,1.60 408.90,1.60"/>
    </edge>
    <edge id=":C_2" function="internal">
        <lane id=":C_2_0" index="0" speed="8.37" length="3.90" width="3.20" shape="409.23,-9.10 410.20,-8.48 410.93,-8.16 411.72,-8.02 412.87,-8.00"/>
    </edge>
    <edge id=":C_3" function="internal">
        <lane id=":C_3_0" index="0" speed="13.89" length="3.97" width="3.20" shape="408.90,-4.80 412.87,-4.80"/>
        <lane id=":C_3_1" index="1" speed="13.89" length="3.97" width="3.20" shape="408.90,-1.60 412.87,-1.60"/>
    </edge>
    <edge id=":D_0" function="internal">
        <lane id=":D_0_0" index="0" speed="13.89" length="8.00" width="3.20" shape="524.00,4.80 516.00,4.80"/>
        <lane id=":D_0_1" index="1" speed="13.89" length="8.00" width="3.20" shape="524.00,1.60 516.00,1.60"/>
    </edge>
    <edge id=":D_2" function="internal">
        <lane id=":D_2_0" index="0" speed="13.89" length="8.00" width="3.20" shape="516.00,-4.80 524.00,-4.80"/>
        <lane id=":D_2_1" index="1" speed="13.89" length="8.00" width="3.20" shape="516.00,-1.60 524.00,-1.60"/>
    </edge>

    <edge id="AB" from="A" to="B" priority="2">
        <lane id="AB_0" index="0" speed="13.89" length="138.80" width="3.20" shape="157.20,-8.00 296.00,-8.00"/>
        <lane id="AB_1" index="1" speed="13.89" length="138.80" width="3.20" shape="157.20,-4.80 296.00,-4.80"/>
        <lane id="AB_2" index="2" speed="13.89" length="138.80" width="3.20" shape="157.20,-1.60 296.00,-1.60"/>
    </edge>
    <edge id="AN" from="A" to="AN" priority="1">
        <lane id="AN_0" index="0" speed="13.89" length="139.60" width="3.20" shape="151.60,10.40 151.60,150.00"/>
    </edge>
    <edge id="AS" from="A" to="AS" priority="1">
        <lane id="AS_0" index="0" speed="13.89" length="136.40" width="3.20" shape="148.40,-13.60 148.40,-150.00"/>
    </edge>
    <edge id="AW" from="A" to="W" priority="2">
        <lane id="AW_0" index="0" speed="13.89" length="142.80" width="3.20" shape="142.80,4.80 0.00,4.80"/>
        <lane id="AW_1" index="1" speed="13.89" length="142.80" width="3.20" shape="142.80,1.60 0.00,1.60"/>
    </edge>
    <edge id="BA" from="B" to="A" priority="2">
        <lane id="BA_0" index="0" speed="13.89" length="138.80" width="3.20" shape="296.00,4.80 157.20,4.80"/>
        <lane id="BA_1" index="1" speed="13.89" length="138.80" width="3.20" shape="296.00,1.60 157.20,1.60"/>
    </edge>
    <edge id="BC" from="B" to="C" priority="2">
        <lane id="BC_0" index="0" speed="13.89" length="104.90" width="3.20" shape="304.00,-4.80 408.90,-4.80"/>
        <lane id="BC_1" index="1" speed="13.89" length="104.90" width="3.20" shape="304.00,-1.60 408.90,-1.60"/>
    </edge>
    <edge id="CB" from="C" to="B" priority="2">
        <lane id="CB_0" index="0" speed="13.89" length="104.90" width="3.20" shape="408.90,4.80 304.00,4.80"/>
        <lane id="CB_1" index="1" speed="13.89" length="104.90" width="3.20" shape="408.90,1.60 304.00,1.60"/>
    </edge>
    <edge id="CD" from="C" to="D" priority="2">
        <lane id="CD_0" index="0" speed="13.89" length="103.13" width="3.20" shape="412.87,-8.00 516.00,-8.00"/>
        <lane id="CD_1" index="1" speed="13.89" length="103.13" width="3.20" shape="412.87,-4.80 516.00,-4.80"/>
        <lane id="CD_2" index="2" speed="13.89" length="103.13" width="3.20" shape="412.87,-1.60 516.00,-1.60"/>
    </edge>
    <edge id="DC" from="D" to="C" priority="2">
        <lane id="DC_0" index="0" speed="13.89" length="103.13" width="3.20" shape="516.00,4.80 412.87,4.80"/>
        <lane id="DC_1" index="1" speed="13.89" length="103.13" width="3.20" shape="516.00,1.60 412.87,1.60"/>
    </edge>
    <edge id="DE" from="D" to="E" priority="2">
        <lane id="DE_0" index="0" speed="13.89" length="176.00" width="3.20" shape="524.00,-4.80 700.00,-4.80"/>
        <lane id="DE_1" index="1" speed="13.89" length="176.00" width="3.20" shape="524.00,-1.60 700.00,-1.60"/>
    </edge>
    <edge id="ED" from="E" to="D" priority="2">
        <lane id="ED_0" index="0" speed="13.89" length="176.00" width="3.20" shape="700.00,4.80 524.00,4.80"/>
        <lane id="ED_1" index="1" speed="13.89" length="176.00" width="3.20" shape="700.00,1.60 524.00,1.60"/>
    </edge>
    <edge id="NA" from="AN" to="A" priority="1">
        <lane id="NA_0" index="0" speed="13.89" length="139.60" width="3.20" shape="148.40,150.00 148.40,10.40"/>
    </edge>
    <edge id="RC" from="R" to="C" priority="1">
        <lane id="RC_0" index="0" speed="13.89" length="130.22" width="3.20" shape="300.89,-81.33 409.23,-9.10"/>
    </edge>
    <edge id="SA" from="AS" to="A" priority="1">
        <lane id="SA_0" index="0" speed="13.89" length="136.40" width="3.20" shape="151.60,-150.00 151.60,-13.60"/>
    </edge>
    <edge id="WA" from="W" to="A" priority="2">
        <lane id="WA_0" index="0" speed="13.89" length="142.80" width="3.20" shape="0.00,-8.00 142.80,-8.00"/>
        <lane id="WA_1" index="1" speed="13.89" length="142.80" width="3.20" shape="0.00,-4.80 142.80,-4.80"/>
        <lane id="WA_2" index="2" speed="13.89" length="142.80" width="3.20" shape="0.00,-1.60 142.80,-1.60"/>
    </edge>

    <tlLogic id="A" type="static" programID="0" offset="0">
        <phase duration="42" state="rrrGGGgrrrGGGGg"/>
        <phase duration="3"  state="rrryyyyrrryyyyy"/>
        <phase duration="42" state="GGgrrrrGGgrrrrr"/>
        <phase duration="3"  state="yyyrrrryyyrrrrr"/>
    </tlLogic>

    <junction id="A" type="traffic_light" x="150.00" y="0.00" incLanes="NA_0 BA_0 BA_1 SA_0 WA_0 WA_1 WA_2" intLanes=":A_0_0 :A_1_0 :A_15_0 :A_3_0 :A_4_0 :A_4_1 :A_16_0 :A_7_0 :A_8_0 :A_17_0 :A_10_0 :A_11_0 :A_11_1 :A_11_2 :A_18_0" shape="146.80,10.40 153.20,10.40 153.64,8.18 154.20,7.40 154.98,6.84 155.98,6.51 157.20,6.40 157.20,-9.60 154.98,-10.04 154.20,-10.60 153.64,-11.38 153.31,-12.38 153.20,-13.60 146.80,-13.60 146.36,-11.38 145.80,-10.60 145.02,-10.04 144.02,-9.71 142.80,-9.60 142.80,6.40 145.02,6.84 145.80,7.40 146.36,8.18 146.69,9.18">
        <request index="0"  response="000000000110000" foes="000000000110000" cont="0"/>
        <request index="1"  response="111110001110000" foes="111111001110000" cont="0"/>
        <request index="2"  response="111100101110000" foes="111100101110000" cont="1"/>
        <request index="3"  response="000000000000000" foes="100000100000000" cont="0"/>
        <request index="4"  response="000000000000100" foes="100001100000111" cont="0"/>
        <request index="5"  response="000001000000100" foes="100001100000111" cont="0"/>
        <request index="6"  response="011111000000100" foes="011111100000110" cont="1"/>
        <request index="7"  response="011100000000000" foes="011100000000000" cont="0"/>
        <request index="8"  response="111100001111000" foes="111100001111100" cont="0"/>
        <request index="9"  response="111100001110010" foes="111100001110010" cont="1"/>
        <request index="10" response="000000000000000" foes="000000001000010" cont="0"/>
        <request index="11" response="000001000000000" foes="000001111000110" cont="0"/>
        <request index="12" response="000001000000000" foes="000001111000110" cont="0"/>
        <request index="13" response="000001000000100" foes="000001111000110" cont="0"/>
        <request index="14" response="000001000111100" foes="000001100111110" cont="1"/>
    </junction>
    <junction id="AN" type="dead_end" x="150.00" y="150.00" incLanes="AN_0" intLanes="" shape="150.00,150.00 153.20,150.00 150.00,150.00"/>
    <junction id="AS" type="dead_end" x="150.00" y="-150.00" incLanes="AS_0" intLanes="" shape="150.00,-150.00 146.80,-150.00 150.00,-150.00"/>
    <junction id="B" type="priority" x="300.00" y="0.00" incLanes="CB_0 CB_1 AB_0 AB_1 AB_2" intLanes=":B_0_0 :B_0_1 :B_2_0 :B_2_1" shape="304.00,6.40 304.00,-6.40 300.97,-7.23 299.03,-8.77 297.79,-9.36 296.00,-9.60 296.00,6.40">
        <request index="0" response="0000" foes="0000" cont="0"/>
        <request index="1" response="0000" foes="0000" cont="0"/>
        <request index="2" response="0000" foes="0000" cont="0"/>
        <request index="3" response="0000" foes="0000" cont="0"/>
    </junction>
    <junction id="C" type="priority" x="420.00" y="0.00" incLanes="DC_0 DC_1 RC_0 BC_0 BC_1" intLanes=":C_0_0 :C_0_1 :C_2_0 :C_3_0 :C_3_1" shape="412.87,6.40 412.87,-9.60 411.78,-9.64 411.40,-9.72 411.05,-9.86 410.64,-10.09 410.12,-10.43 408.35,-7.77 409.32,-7.01 409.51,-6.74 409.51,-6.55 409.30,-6.44 408.90,-6.40 408.90,6.40">
        <request index="0" response="00000" foes="00000" cont="0"/>
        <request index="1" response="00000" foes="00000" cont="0"/>
        <request index="2" response="00000" foes="00000" cont="0"/>
        <request index="3" response="00000" foes="00000" cont="0"/>
        <request index="4" response="00000" foes="00000" cont="0"/>
    </junction>
    <junction id="D" type="priority" x="520.00" y="0.00" incLanes="ED_0 ED_1 CD_0 CD_1 CD_2" intLanes=":D_0_0 :D_0_1 :D_2_0 :D_2_1" shape="524.00,6.40 524.00,-6.40 520.97,-7.23 519.03,-8.77 517.79,-9.36 516.00,-9.60 516.00,6.40">
        <request index="0" response="0000" foes="0000" cont="0"/>
        <request index="1" response="0000" foes="0000" cont="0"/>
        <request index="2" response="0000" foes="0000" cont="0"/>
        <request index="3" response="0000" foes="0000" cont="0"/>
    </junction>
    <junction id="E" type="dead_end" x="700.00" y="0.00" incLanes="DE_0 DE_1" intLanes="" shape="700.00,0.00 700.00,-6.40 700.00,0.00"/>
    <junction id="R" type="dead_end" x="300.00" y="-80.00" incLanes="" intLanes="" shape="300.00,-80.00 301.78,-82.66"/>
    <junction id="W" type="dead_end" x="0.00" y="0.00" incLanes="AW_0 AW_1" intLanes="" shape="0.00,0.00 0.00,6.40 0.00,0.00"/>

    <junction id=":A_15_0" type="internal" x="149.06" y="4.89" incLanes=":A_2_0 SA_0" intLanes=":A_4_0 :A_4_1 :A_6_0 :A_7_0 :A_8_0 :A_11_0 :A_11_1 :A_11_2 :A_14_0"/>
    <junction id=":A_16_0" type="internal" x="154.26" y="0.87" incLanes=":A_6_0 WA_0 WA_1 WA_2" intLanes=":A_1_0 :A_2_0 :A_8_0 :A_9_0 :A_10_0 :A_11_0 :A_11_1 :A_11_2"/>
    <junction id=":A_17_0" type="internal" x="150.92" y="-6.59" incLanes=":A_9_0 NA_0" intLanes=":A_0_0 :A_1_0 :A_4_0 :A_4_1 :A_6_0 :A_11_0 :A_11_1 :A_11_2 :A_14_0"/>
    <junction id=":A_18_0" type="internal" x="146.44" y="-0.89" incLanes=":A_14_0 BA_0 BA_1" intLanes=":A_1_0 :A_2_0 :A_3_0 :A_4_0 :A_4_1 :A_8_0 :A_9_0"/>

    <connection from="AB" to="BC" fromLane="1" toLane="0" via=":B_2_0" dir="s" state="M"/>
    <connection from="AB" to="BC" fromLane="2" toLane="1" via=":B_2_1" dir="s" state="M"/>
    <connection from="BA" to="AN" fromLane="0" toLane="0" via=":A_3_0" tl="A" linkIndex="3" dir="r" state="O"/>
    <connection from="BA" to="AW" fromLane="0" toLane="0" via=":A_4_0" tl="A" linkIndex="4" dir="s" state="O"/>
    <connection from="BA" to="AW" fromLane="1" toLane="1" via=":A_4_1" tl="A" linkIndex="5" dir="s" state="O"/>
    <connection from="BA" to="AS" fromLane="1" toLane="0" via=":A_6_0" tl="A" linkIndex="6" dir="l" state="o"/>
    <connection from="BC" to="CD" fromLane="0" toLane="1" via=":C_3_0" dir="s" state="M"/>
    <connection from="BC" to="CD" fromLane="1" toLane="2" via=":C_3_1" dir="s" state="M"/>
    <connection from="CB" to="BA" fromLane="0" toLane="0" via=":B_0_0" dir="s" state="M"/>
    <connection from="CB" to="BA" fromLane="1" toLane="1" via=":B_0_1" dir="s" state="M"/>
    <connection from="CD" to="DE" fromLane="1" toLane="0" via=":D_2_0" dir="s" state="M"/>
    <connection from="CD" to="DE" fromLane="2" toLane="1" via=":D_2_1" dir="s" state="M"/>
    <connection from="DC" to="CB" fromLane="0" toLane="0" via=":C_0_0" dir="s" state="M"/>
    <connection from="DC" to="CB" fromLane="1" toLane="1" via=":C_0_1" dir="s" state="M"/>
    <connection from="ED" to="DC" fromLane="0" toLane="0" via=":D_0_0" dir="s" state="M"/>
    <connection from="ED" to="DC" fromLane="1" toLane="1" via=":D_0_1" dir="s" state="M"/>
    <connection from="NA" to="AW" fromLane="0" toLane="0" via=":A_0_0" tl="A" linkIndex="0" dir="r" state="o"/>
    <connection from="NA" to="AS" fromLane="0" toLane="0" via=":A_1_0" tl="A" linkIndex="1" dir="s" state="o"/>
    <connection from="NA" to="AB" fromLane="0" toLane="2" via=":A_2_0" tl="A" linkIndex="2" dir="l" state="o"/>
    <connection from="RC" to="CD" fromLane="0" toLane="0" via=":C_2_0" dir="s" state="M"/>
    <connection from="SA" to="AB" fromLane="0" toLane="0" via=":A_7_0" tl="A" linkIndex="7" dir="r" state="o"/>
    <connection from="SA" to="AN" fromLane="0" toLane="0" via=":A_8_0" tl="A" linkIndex="8" dir="s" state="o"/>
    <connection from="SA" to="AW" fromLane="0" toLane="1" via=":A_9_0" tl="A" linkIndex="9" dir="l" state="o"/>
    <connection from="WA" to="AS" fromLane="0" toLane="0" via=":A_10_0" tl="A" linkIndex="10" dir="r" state="O"/>
    <connection from="WA" to="AB" fromLane="0" toLane="0" via=":A_11_0" tl="A" linkIndex="11" dir="s" state="O"/>
    <connection from="WA" to="AB" fromLane="1" toLane="1" via=":A_11_1" tl="A" linkIndex="12" dir="s" state="O"/>
    <connection from="WA" to="AB" fromLane="2" toLane="2" via=":A_11_2" tl="A" linkIndex="13" dir="s" state="O"/>
    <connection from="WA" to="AN" fromLane="2" toLane="0" via=":A_14_0" tl="A" linkIndex="14" dir="l" state="o"/>

    <connection from=":A_0" to="AW" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":A_1" to="AS" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":A_2" to="AB" fromLane="0" toLane="2" via=":A_15_0" dir="l" state="m"/>
    <connection from=":A_15" to="AB" fromLane="0" toLane="2" dir="l" state="M"/>
    <connection from=":A_3" to="AN" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":A_4" to="AW" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":A_4" to="AW" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":A_6" to="AS" fromLane="0" toLane="0" via=":A_16_0" dir="l" state="m"/>
    <connection from=":A_16" to="AS" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":A_7" to="AB" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":A_8" to="AN" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":A_9" to="AW" fromLane="0" toLane="1" via=":A_17_0" dir="l" state="m"/>
    <connection from=":A_17" to="AW" fromLane="0" toLane="1" dir="l" state="M"/>
    <connection from=":A_10" to="AS" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":A_11" to="AB" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":A_11" to="AB" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":A_11" to="AB" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":A_14" to="AN" fromLane="0" toLane="0" via=":A_18_0" dir="l" state="m"/>
    <connection from=":A_18" to="AN" fromLane="0" toLane="0" dir="l" state="M"/>
    <connection from=":B_0" to="BA" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":B_0" to="BA" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":B_2" to="BC" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":B_2" to="BC" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":C_0" to="CB" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_0" to="CB" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":C_2" to="CD" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_3" to="CD" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":C_3" to="CD" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from=":D_0" to="DC" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":D_0" to="DC" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":D_2" to="DE" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":D_2" to="DE" fromLane="1" toLane="1" dir="s" state="M"/>

</net>
