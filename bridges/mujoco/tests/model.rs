//! The generated MJCF without MuJoCo: options refused with their names,
//! the joints in the chain's order, the keyframe, the wall where the
//! trocar is; and the library lookup's errors.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::Path;

use trocar_mujoco::{Error, ModelOptions, Wall, find_library, generate};

fn lwa3() -> trocar_kinematics::SerialChain {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots/schunk-lwa3-endoscope.toml");
    trocar_kinematics::load_robot(&p, None, None).unwrap()
}

const Q0: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];

fn key_qpos(xml: &str) -> Vec<f64> {
    let doc = roxmltree::Document::parse(xml).unwrap();
    let key = doc
        .descendants()
        .find(|n| n.has_tag_name("key"))
        .expect("a keyframe");
    assert_eq!(key.attribute("name"), Some("initial"));
    key.attribute("qpos")
        .unwrap()
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect()
}

/// A change to the default options.
type Edit = Box<dyn Fn(&mut ModelOptions)>;

#[test]
fn bad_options_are_refused_naming_the_option() {
    let chain = lwa3();
    let cases: Vec<(&str, Edit)> = vec![
        ("timestep", Box::new(|o| o.timestep = 0.0)),
        ("timestep", Box::new(|o| o.timestep = 0.5)),
        (
            "link_masses",
            Box::new(|o| o.link_masses.pop().map(|_| ()).unwrap()),
        ),
        ("link_masses", Box::new(|o| o.link_masses[2] = -1.0)),
        ("kp", Box::new(|o| o.kp[0] = f64::NAN)),
        ("kv", Box::new(|o| o.kv[0] = -0.1)),
        ("link_radius", Box::new(|o| o.link_radius = 0.0)),
        (
            "wall_stiffness",
            Box::new(|o| {
                o.wall = Some(Wall {
                    point: [0.0; 3],
                    stiffness: 0.0,
                    damping: 1.0,
                });
            }),
        ),
        ("inertials", Box::new(|o| o.inertials = Some(vec![None; 3]))),
    ];
    for (name, edit) in cases {
        let mut o = ModelOptions::defaults(7);
        edit(&mut o);
        match generate(&chain, &Q0, &o) {
            Err(Error::Option(m)) => assert!(m.starts_with(name), "{name}: {m}"),
            other => panic!("{name}: {other:?}"),
        }
    }
    let err = generate(&chain, &Q0[..6], &ModelOptions::defaults(7)).unwrap_err();
    assert!(
        err.to_string().contains("6 values for a 7-joint robot"),
        "{err}"
    );
}

#[test]
fn the_model_has_the_chains_joints_and_the_wall_where_the_trocar_is() {
    let chain = lwa3();
    let mut o = ModelOptions::defaults(7);
    let plain = generate(&chain, &Q0, &o).unwrap();
    assert!(!plain.wall && !plain.xml.contains("abdominal_wall"));
    assert_eq!(key_qpos(&plain.xml), Q0.to_vec());
    let doc = roxmltree::Document::parse(&plain.xml).unwrap();
    let joints: Vec<&str> = doc
        .descendants()
        .filter(|n| n.has_tag_name("joint") && n.attribute("name").is_some())
        .map(|n| n.attribute("name").unwrap())
        .collect();
    let ours: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(joints, ours);
    let actuators = doc
        .descendants()
        .filter(|n| n.has_tag_name("position"))
        .count();
    assert_eq!(actuators, 7);

    // The trocar at the start pose's effector: nothing pushed at the start.
    let tip = chain.fkm(&Q0).unwrap();
    let p = tip.translation();
    o.wall = Some(Wall {
        point: p,
        stiffness: 1000.0,
        damping: 5.0,
    });
    let at = generate(&chain, &Q0, &o).unwrap();
    let q = key_qpos(&at.xml);
    assert_eq!(q.len(), 10);
    assert!(q[7..].iter().all(|v| v.abs() < 1e-12), "{q:?}");
    // A trocar 3 mm beside the shaft and 20 mm along it: the slide starts
    // 20 mm in, the wall 3 mm pushed.
    let z = tip.rotation().rotate([0.0, 0.0, 1.0]);
    let x = tip.rotation().rotate([1.0, 0.0, 0.0]);
    let off: Vec<f64> = (0..3).map(|k| p[k] + 0.02 * z[k] + 0.003 * x[k]).collect();
    o.wall = Some(Wall {
        point: [off[0], off[1], off[2]],
        stiffness: 1000.0,
        damping: 5.0,
    });
    let q = key_qpos(&generate(&chain, &Q0, &o).unwrap().xml);
    assert!((q[7] - 0.02).abs() < 1e-12, "slide {}", q[7]);
    let pushed = q[8].hypot(q[9]);
    assert!((pushed - 0.003).abs() < 1e-12, "wall pushed {pushed}");
}

#[test]
fn the_library_lookup_says_what_it_tried_and_how_to_install() {
    let err = find_library(Some(Path::new("/nonexistent/libmujoco.so")), None).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("no such file") && text.contains("pip install mujoco"),
        "{text}"
    );
    let empty = std::env::temp_dir().join(format!("trocar-mujoco-empty-{}", std::process::id()));
    std::fs::create_dir_all(&empty).unwrap();
    let text = find_library(Some(&empty), None).unwrap_err().to_string();
    assert!(text.contains("no libmujoco.so in this directory"), "{text}");
    let _ = std::fs::remove_dir(&empty);
}
