<?xml version="1.0" encoding="UTF-8"?>
<!-- The ego's vType for the city scenarios (the same as in ../vtypes.add.xml); the background traffic's
     vTypes come with each network's own route file. No route here: the env adds the ego's route. -->
<additional>
    <vType id="ego" vClass="passenger" length="4.5" width="1.8" minGap="2.0" maxSpeed="10.0"
           accel="2.5" decel="5.0" emergencyDecel="9.0" carFollowModel="IDM" speedDev="0" color="0,160,255"/>
</additional>
