<?xml version="1.0" encoding="UTF-8"?>
<!-- Vehicle types shared by all scenarios. Sizes are realistic (SUMO's defaults per class);
     car following is IDM (Treiber et al., 2000) without driver imperfection (speedDev 0)
     so that SUMO itself is deterministic and all randomness comes from the env's seed. -->
<additional>
    <vType id="ego" vClass="passenger" length="4.5" width="1.8" minGap="2.0" maxSpeed="10.0"
           accel="2.5" decel="5.0" emergencyDecel="9.0" carFollowModel="IDM" speedDev="0" color="0,160,255"/>
    <vType id="sedan" vClass="passenger" length="4.5" width="1.8" minGap="2.0" maxSpeed="6.0"
           accel="1.5" decel="3.0" emergencyDecel="9.0" tau="1.0" delta="4" carFollowModel="IDM"
           speedDev="0" color="220,220,220"/>
    <vType id="truck" vClass="truck" length="7.1" width="2.4" minGap="2.5" maxSpeed="4.5"
           accel="1.0" decel="2.5" emergencyDecel="7.0" tau="1.5" delta="4" carFollowModel="IDM"
           speedDev="0" color="230,160,40"/>
    <vType id="bus" vClass="bus" length="12.0" width="2.5" minGap="2.5" maxSpeed="4.5"
           accel="0.8" decel="2.5" emergencyDecel="7.0" tau="1.5" delta="4" carFollowModel="IDM"
           speedDev="0" color="240,220,60"/>
    <vType id="motorcycle" vClass="motorcycle" length="2.2" width="0.9" minGap="1.5" maxSpeed="7.0"
           accel="2.5" decel="5.0" emergencyDecel="9.0" tau="0.8" delta="4" carFollowModel="IDM"
           speedDev="0" color="200,60,200"/>
    <route id="main" edges="road"/>
</additional>
