<?xml version="1.0"?>
<OpenSimDocument Version="40000"><XsensDataReaderSettings><experimental_sensors><ExperimentalSensor name="_1"><name_in_model>head_imu</name_in_model></ExperimentalSensor></experimental_sensors></XsensDataReaderSettings></OpenSimDocument>
