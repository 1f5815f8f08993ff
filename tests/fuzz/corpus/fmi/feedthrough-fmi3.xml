<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="feedthrough" instantiationToken="{trocar-test-feedthrough-fmi3}" description="every type as input and output" generationTool="trocar tests/fmus/build.py" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="feedthrough" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="false" canSerializeFMUState="false" providesIntermediateUpdate="false" hasEventMode="false"/>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="999" causality="independent" variability="continuous"/>
    <Float64 name="real_in" valueReference="0" causality="input" variability="continuous" start="0.0"/>
    <Float64 name="real_out" valueReference="1" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="real_param" valueReference="2" causality="parameter" variability="fixed" initial="exact" start="1.5"/>
    <Int32 name="int_in" valueReference="100" causality="input" variability="discrete" start="0"/>
    <Int32 name="int_out" valueReference="101" causality="output" variability="discrete" initial="calculated"/>
    <Int32 name="int_param" valueReference="102" causality="parameter" variability="fixed" initial="exact" start="7"/>
    <Boolean name="bool_in" valueReference="200" causality="input" variability="discrete" start="false"/>
    <Boolean name="bool_out" valueReference="201" causality="output" variability="discrete" initial="calculated"/>
    <Boolean name="bool_param" valueReference="202" causality="parameter" variability="fixed" initial="exact" start="true"/>
    <String name="string_in" valueReference="300" causality="input" variability="discrete"><Start value=""/></String>
    <String name="string_out" valueReference="301" causality="output" variability="discrete" initial="calculated"></String>
    <String name="string_param" valueReference="302" causality="parameter" variability="fixed" initial="exact"><Start value="param"/></String>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
    <Output valueReference="101"/>
    <Output valueReference="201"/>
    <Output valueReference="301"/>
    <InitialUnknown valueReference="1"/>
    <InitialUnknown valueReference="101"/>
    <InitialUnknown valueReference="201"/>
    <InitialUnknown valueReference="301"/>
  </ModelStructure>
</fmiModelDescription>
