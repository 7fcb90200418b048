<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="PdController" guid="{6f1d3c2a-8a52-4a4e-9b1e-2f6c0d7e5a10}"
    description="Sampled PD controller of a two-joint arm (an example FMU in plain C)"
    generationTool="scara-cosim examples/pd_controller (hand-written C)" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="PdController" canHandleVariableCommunicationStepSize="true"
      canBeInstantiatedOnlyOncePerProcess="false"/>
  <UnitDefinitions>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="rad/s"><BaseUnit s="-1" rad="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="N.m/rad"><BaseUnit kg="1" m="2" s="-2" rad="-1"/></Unit>
    <Unit name="N.m.s/rad"><BaseUnit kg="1" m="2" s="-1" rad="-1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.01"/>
  <ModelVariables>
    <!-- index 1-4: inputs; the value references are pd_controller.c's enum -->
    <ScalarVariable name="q1" valueReference="0" causality="input" variability="continuous" description="angle of joint 1">
      <Real unit="rad" start="0"/></ScalarVariable>
    <ScalarVariable name="q2" valueReference="1" causality="input" variability="continuous" description="angle of joint 2">
      <Real unit="rad" start="0"/></ScalarVariable>
    <ScalarVariable name="qd1" valueReference="2" causality="input" variability="continuous" description="rate of joint 1">
      <Real unit="rad/s" start="0"/></ScalarVariable>
    <ScalarVariable name="qd2" valueReference="3" causality="input" variability="continuous" description="rate of joint 2">
      <Real unit="rad/s" start="0"/></ScalarVariable>
    <!-- index 5-6: outputs -->
    <ScalarVariable name="tau1" valueReference="4" causality="output" variability="discrete" description="torque of joint 1, held between samples">
      <Real unit="N.m"/></ScalarVariable>
    <ScalarVariable name="tau2" valueReference="5" causality="output" variability="discrete" description="torque of joint 2, held between samples">
      <Real unit="N.m"/></ScalarVariable>
    <!-- parameters -->
    <ScalarVariable name="kp1" valueReference="6" causality="parameter" variability="tunable" description="proportional gain, joint 1">
      <Real unit="N.m/rad" start="400" min="0"/></ScalarVariable>
    <ScalarVariable name="kp2" valueReference="7" causality="parameter" variability="tunable" description="proportional gain, joint 2">
      <Real unit="N.m/rad" start="200" min="0"/></ScalarVariable>
    <ScalarVariable name="kd1" valueReference="8" causality="parameter" variability="tunable" description="derivative gain, joint 1">
      <Real unit="N.m.s/rad" start="80" min="0"/></ScalarVariable>
    <ScalarVariable name="kd2" valueReference="9" causality="parameter" variability="tunable" description="derivative gain, joint 2">
      <Real unit="N.m.s/rad" start="40" min="0"/></ScalarVariable>
    <ScalarVariable name="Ts" valueReference="10" causality="parameter" variability="fixed" description="sample period: samples at t_k = k Ts">
      <Real unit="s" start="0.01" min="1e-6"/></ScalarVariable>
    <ScalarVariable name="ref_offset1" valueReference="11" causality="parameter" variability="fixed" description="reference of joint 1: ref_offset1 - ref_amp1 cos(ref_omega t)">
      <Real unit="rad" start="0"/></ScalarVariable>
    <ScalarVariable name="ref_amp1" valueReference="12" causality="parameter" variability="fixed" description="amplitude of the reference of joint 1">
      <Real unit="rad" start="1"/></ScalarVariable>
    <ScalarVariable name="ref_offset2" valueReference="13" causality="parameter" variability="fixed" description="reference of joint 2: ref_offset2 - ref_amp2 cos(ref_omega t)">
      <Real unit="rad" start="2"/></ScalarVariable>
    <ScalarVariable name="ref_amp2" valueReference="14" causality="parameter" variability="fixed" description="amplitude of the reference of joint 2">
      <Real unit="rad" start="1"/></ScalarVariable>
    <ScalarVariable name="ref_omega" valueReference="15" causality="parameter" variability="fixed" description="angular frequency of the reference">
      <Real unit="rad/s" start="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="5" dependencies="1 2 3 4"/>
      <Unknown index="6" dependencies="1 2 3 4"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="5" dependencies="1 2 3 4"/>
      <Unknown index="6" dependencies="1 2 3 4"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
