<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Stepper" guid="{6a1c3b52-1f0e-4d8e-9a57-3c1d2e4f5a60}"
  description="exact integrator, fixed 10 ms communication step (hand-written test FMU)"
  generationTool="hand" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="stepper" canHandleVariableCommunicationStepSize="false"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="body.x" valueReference="0" causality="output" variability="continuous" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="body.u" valueReference="1" causality="input" variability="continuous">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="gain" valueReference="2" causality="parameter" variability="fixed" initial="exact">
      <Real start="1" min="0" max="10"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
