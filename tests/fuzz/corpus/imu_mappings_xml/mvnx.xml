<?xml version="1.0"?>
<mvnx version="4"><subject/></mvnx>
