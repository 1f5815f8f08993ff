<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="trocar_camera_rcm" instantiationToken="{2eb0dcea-7c18-d2b6-0db1-019b454edf91}" description="trocar's RCM camera controller (thesis ch. 3) for schunk-lwa3-endoscope: camera commands and joint positions in, joint position commands out" generationTool="trocar 0.1.0" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="trocar_camera_rcm" canHandleVariableCommunicationStepSize="false" canGetAndSetFMUState="false" canSerializeFMUState="false" providesIntermediateUpdate="false" hasEventMode="false" canReturnEarlyAfterIntermediateUpdate="false" fixedInternalStepSize="1.0"/>
  <DefaultExperiment startTime="0.0" stopTime="100.0" stepSize="1.0"/>
  <ModelVariables>
    <Float64 name="time" valueReference="27" causality="independent" variability="continuous" description="simulation time [s]"/>
    <Float64 name="u_alpha" valueReference="0" causality="input" variability="continuous" description="camera command: rotation about the image x axis" start="0.0"/>
    <Float64 name="u_beta" valueReference="1" causality="input" variability="continuous" description="camera command: rotation about the image y axis" start="0.0"/>
    <Float64 name="u_gamma" valueReference="2" causality="input" variability="continuous" description="camera command: rotation about the optical axis" start="0.0"/>
    <Float64 name="u_z" valueReference="3" causality="input" variability="continuous" description="camera command: insertion along the shaft" start="0.0"/>
    <Float64 name="q_1" valueReference="4" causality="input" variability="continuous" description="measured position of lwa3_joint1" start="0.0"/>
    <Float64 name="q_2" valueReference="5" causality="input" variability="continuous" description="measured position of lwa3_joint2" start="0.75"/>
    <Float64 name="q_3" valueReference="6" causality="input" variability="continuous" description="measured position of lwa3_joint3" start="0.0"/>
    <Float64 name="q_4" valueReference="7" causality="input" variability="continuous" description="measured position of lwa3_joint4" start="0.75"/>
    <Float64 name="q_5" valueReference="8" causality="input" variability="continuous" description="measured position of lwa3_joint5" start="0.0"/>
    <Float64 name="q_6" valueReference="9" causality="input" variability="continuous" description="measured position of lwa3_joint6" start="1.5"/>
    <Float64 name="q_7" valueReference="10" causality="input" variability="continuous" description="measured position of lwa3_joint7" start="0.0"/>
    <Float64 name="q_cmd_1" valueReference="11" causality="output" variability="discrete" initial="calculated" description="position command for lwa3_joint1"/>
    <Float64 name="q_cmd_2" valueReference="12" causality="output" variability="discrete" initial="calculated" description="position command for lwa3_joint2"/>
    <Float64 name="q_cmd_3" valueReference="13" causality="output" variability="discrete" initial="calculated" description="position command for lwa3_joint3"/>
    <Float64 name="q_cmd_4" valueReference="14" causality="output" variability="discrete" initial="calculated" description="position command for lwa3_joint4"/>
    <Float64 name="q_cmd_5" valueReference="15" causality="output" variability="discrete" initial="calculated" description="position command for lwa3_joint5"/>
    <Float64 name="q_cmd_6" valueReference="16" causality="output" variability="discrete" initial="calculated" description="position command for lwa3_joint6"/>
    <Float64 name="q_cmd_7" valueReference="17" causality="output" variability="discrete" initial="calculated" description="position command for lwa3_joint7"/>
    <Float64 name="rcm_error" valueReference="18" causality="output" variability="discrete" initial="calculated" description="distance of the trocar point from the shaft line at the joints the step started from [m]"/>
    <Float64 name="task_error" valueReference="19" causality="output" variability="discrete" initial="calculated" description="norm of the controller's task error e(k)"/>
    <Float64 name="halted" valueReference="20" causality="output" variability="discrete" initial="calculated" description="1 while the controller holds (singularity, invalid input), else 0"/>
    <Float64 name="gain" valueReference="21" causality="parameter" variability="fixed" initial="exact" description="K, the control gain [1/s]" start="0.3"/>
    <Float64 name="period" valueReference="22" causality="parameter" variability="fixed" initial="exact" description="the controller period: every doStep must be this long [s]" start="1.0"/>
    <Float64 name="interpolation_threshold" valueReference="23" causality="parameter" variability="fixed" initial="exact" description="e_a, the error above which the path is interpolated" start="0.01"/>
    <Float64 name="step_tolerance" valueReference="24" causality="parameter" variability="fixed" initial="exact" description="the error at which an interpolated point counts as reached" start="0.001"/>
    <Float64 name="singularity_threshold" valueReference="25" causality="parameter" variability="fixed" initial="exact" description="sigma_min below which the controller halts" start="0.001"/>
    <Int32 name="interpolation_points" valueReference="26" causality="parameter" variability="fixed" initial="exact" description="N, points of the constrained interpolation" start="5"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="11"/>
    <Output valueReference="12"/>
    <Output valueReference="13"/>
    <Output valueReference="14"/>
    <Output valueReference="15"/>
    <Output valueReference="16"/>
    <Output valueReference="17"/>
    <Output valueReference="18"/>
    <Output valueReference="19"/>
    <Output valueReference="20"/>
    <InitialUnknown valueReference="11"/>
    <InitialUnknown valueReference="12"/>
    <InitialUnknown valueReference="13"/>
    <InitialUnknown valueReference="14"/>
    <InitialUnknown valueReference="15"/>
    <InitialUnknown valueReference="16"/>
    <InitialUnknown valueReference="17"/>
    <InitialUnknown valueReference="18"/>
    <InitialUnknown valueReference="19"/>
    <InitialUnknown valueReference="20"/>
  </ModelStructure>
</fmiModelDescription>
