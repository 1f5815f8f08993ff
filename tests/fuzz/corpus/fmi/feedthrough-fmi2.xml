<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="feedthrough" guid="{trocar-test-feedthrough-fmi2}" description="every type as input and output" generationTool="trocar tests/fmus/build.py" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="feedthrough" canHandleVariableCommunicationStepSize="true" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false"/>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="real_in" valueReference="0" causality="input" variability="continuous"><Real start="0.0"/></ScalarVariable>
    <ScalarVariable name="real_out" valueReference="1" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="real_param" valueReference="2" causality="parameter" variability="fixed" initial="exact"><Real start="1.5"/></ScalarVariable>
    <ScalarVariable name="int_in" valueReference="100" causality="input" variability="discrete"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="int_out" valueReference="101" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
    <ScalarVariable name="int_param" valueReference="102" causality="parameter" variability="fixed" initial="exact"><Integer start="7"/></ScalarVariable>
    <ScalarVariable name="bool_in" valueReference="200" causality="input" variability="discrete"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="bool_out" valueReference="201" causality="output" variability="discrete" initial="calculated"><Boolean/></ScalarVariable>
    <ScalarVariable name="bool_param" valueReference="202" causality="parameter" variability="fixed" initial="exact"><Boolean start="true"/></ScalarVariable>
    <ScalarVariable name="string_in" valueReference="300" causality="input" variability="discrete"><String start=""/></ScalarVariable>
    <ScalarVariable name="string_out" valueReference="301" causality="output" variability="discrete" initial="calculated"><String/></ScalarVariable>
    <ScalarVariable name="string_param" valueReference="302" causality="parameter" variability="fixed" initial="exact"><String start="param"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2"/>
      <Unknown index="5"/>
      <Unknown index="8"/>
      <Unknown index="11"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2"/>
      <Unknown index="5"/>
      <Unknown index="8"/>
      <Unknown index="11"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
