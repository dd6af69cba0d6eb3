<?xml version="1.0" encoding="UTF-8" ?>
<XsensDataReaderSettings>
  <experimental_sensors>
    <ExperimentalSensor name="_00B421AF">
      <name_in_model>pelvis_imu</name_in_model>
    </ExperimentalSensor>
    <ExperimentalSensor name="_00B421E6">
      <name_in_model>calcn_r_imu</name_in_model>
    </ExperimentalSensor>
  </experimental_sensors>
  <trial_prefix>MT_012005D6_031-001_</trial_prefix>
</XsensDataReaderSettings>
