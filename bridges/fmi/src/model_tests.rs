//! Unit tests of [`super`] (model.rs).

use super::*;

#[test]
fn parses_both_versions_and_refuses_garbage() {
    let v2 = r#"<?xml version="1.0"?>
<fmiModelDescription fmiVersion="2.0" modelName="lag" guid="{abc}">
  <CoSimulation modelIdentifier="lag" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.01"/>
  <ModelVariables>
<ScalarVariable name="u" valueReference="0" causality="input"><Real start="1"/></ScalarVariable>
<ScalarVariable name="n" valueReference="0" causality="output" variability="discrete" initial="exact"><Integer start="3"/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>"#;
    let md = ModelDescription::parse(v2).unwrap();
    assert_eq!(md.fmi_version, FmiVersion::V2);
    assert_eq!(md.guid, "{abc}");
    assert_eq!(md.default_experiment.step_size, Some(0.01));
    assert_eq!(md.variables[1].ty, VarType::Integer);
    assert_eq!(md.variables[1].start, Some(Value::Integer(3)));
    assert!(md.co_simulation.unwrap().can_handle_variable_step);
    let v3 = r#"<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="t">
  <CoSimulation modelIdentifier="m"/>
  <ModelVariables>
<Float64 name="time" valueReference="0" causality="independent"/>
<String name="s" valueReference="1" causality="parameter" variability="fixed"><Start value="hi"/></String>
<Float32 name="f" valueReference="2"/>
  </ModelVariables>
</fmiModelDescription>"#;
    let md = ModelDescription::parse(v3).unwrap();
    assert_eq!(md.variables[1].start, Some(Value::String("hi".into())));
    assert_eq!(md.variables[2].ty, VarType::Unsupported("Float32"));
    assert_eq!(md.variables[0].causality, Causality::Independent);
    let e = ModelDescription::parse(&v2.replace(
        "valueReference=\"0\" causality=\"input\"",
        "valueReference=\"-1\"",
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("line 6") && e.contains("valueReference"), "{e}");
    assert!(ModelDescription::parse("<html/>").is_err());
    assert!(
        ModelDescription::parse(&v2.replace("2.0", "1.0"))
            .unwrap_err()
            .to_string()
            .contains("FMI 1.0")
    );
    let missing = md.require("nope").unwrap_err().to_string();
    assert!(
        missing.contains("nope") && missing.contains("time"),
        "{missing}"
    );
    assert_eq!(edit_distance("omegaa", "omega"), 1);
    assert_eq!(edit_distance("", "abc"), 3);
    assert_eq!(edit_distance("kitten", "sitting"), 3);
}
