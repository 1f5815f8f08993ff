//! A URDF robot drawn with its own visuals: each in the right frame, where
//! the chain's kinematics puts it, in the file's colours, with its mesh
//! embedded when found — and reported when not.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::{Path, PathBuf};

use trocar_kinematics::{UrdfSource, load_urdf, urdf_source};
use trocar_scene::body::{Frame, Role, Shape, in_room};
use trocar_scene::urdf_body::{resolve, urdf_body_in};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/robots/visuals")
}

fn source() -> UrdfSource {
    urdf_source(&fixture().join("two-links.urdf"), None, Some("tool"))
        .unwrap()
        .unwrap()
}

#[test]
fn every_visual_is_drawn_in_its_frame_where_the_chain_puts_it() {
    let src = source();
    let chain = load_urdf(&src.path, None, Some("tool")).unwrap();
    let body = urdf_body_in(&src, &chain, &[fixture().join("packages")]).unwrap();
    assert!(body.missing.is_empty(), "{:?}", body.missing);
    let frames: Vec<Frame> = body.parts.iter().map(|p| p.frame).collect();
    // base box; upper's cylinder; lower's sphere and mesh; tool's box (hung
    // from `lower` through the fixed flange).
    assert_eq!(
        frames,
        [
            Frame::Base,
            Frame::Link(1),
            Frame::Link(2),
            Frame::Link(2),
            Frame::Link(2)
        ]
    );
    assert!(
        body.parts
            .iter()
            .all(|p| matches!(p.role, Role::Visual { .. }))
    );
    // Colours: a named material, an inline one, none (grey).
    let rgba = |i: usize| match body.parts[i].role {
        Role::Visual { rgba } => rgba,
        _ => unreachable!(),
    };
    assert_eq!(rgba(0), [0, 0, 255, 255]);
    assert_eq!(rgba(1), [255, 128, 0, 255]);
    // The mesh: embedded, its bytes the file's, its scale the URDF's.
    assert_eq!(body.meshes.len(), 1);
    assert_eq!(body.meshes[0].media_type, "model/stl");
    let stl = fixture().join("packages/trocar_fixture/meshes/tetra.stl");
    assert_eq!(body.meshes[0].data, std::fs::read(stl).unwrap());
    assert!(matches!(
        body.parts[3].shape,
        Shape::Mesh {
            scale: [2.0, 2.0, 2.0],
            mesh: 0,
            ..
        }
    ));
    // In the room at a bent configuration: the tool's box is where the
    // chain's effector (the tool link) and the visual's origin put it.
    let q = [0.7, -0.4];
    let links = chain.link_frames(&q).unwrap();
    let eff = chain.fkm(&q).unwrap();
    let placed = in_room(&body.parts[4], &chain.base(), &links, &eff, &eff);
    let Shape::Cuboid { pose, size } = placed else {
        panic!("{placed:?}");
    };
    assert_eq!(size, [0.01, 0.02, 0.04]);
    let visual = trocar_dq::UnitDualQuaternion::from_rotation_translation(
        trocar_dq::Quaternion::from_rpy(0.3, 0.0, 0.0),
        [0.01, 0.0, 0.02],
    );
    let want = eff * visual;
    let (a, b) = (pose.translation(), want.translation());
    for k in 0..3 {
        assert!((a[k] - b[k]).abs() < 1e-12, "{a:?} vs {b:?}");
    }
    assert!(
        pose.rotation().approx_eq(&want.rotation(), 1e-12)
            || pose.rotation().approx_eq(&(-want.rotation()), 1e-12)
    );
    // The upper cylinder's centre: 0.15 m up link 1, which is 0.1 above
    // the base and turned about z only: at z = 0.25 whatever q₁.
    let Shape::Cylinder {
        pose,
        length,
        diameter,
    } = in_room(&body.parts[1], &chain.base(), &links, &eff, &eff)
    else {
        panic!()
    };
    assert!((pose.translation()[2] - 0.25).abs() < 1e-12);
    assert!((length - 0.3).abs() < 1e-15 && (diameter - 0.06).abs() < 1e-15);
}

#[test]
fn a_mesh_not_found_is_reported_not_drawn() {
    let src = source();
    let chain = load_urdf(&src.path, None, Some("tool")).unwrap();
    // The only directory searched does not hold `trocar_fixture`.
    let body = urdf_body_in(&src, &chain, &[std::env::temp_dir()]).unwrap();
    assert_eq!(body.missing.len(), 1, "{:?}", body.missing);
    assert!(
        body.missing[0].contains("package://trocar_fixture/meshes/tetra.stl: not found"),
        "{:?}",
        body.missing
    );
    assert!(body.meshes.is_empty());
    assert!(
        !body
            .parts
            .iter()
            .any(|p| matches!(p.shape, Shape::Mesh { .. }))
    );
}

#[test]
fn package_names_resolve_as_ros_does() {
    let urdf = fixture().join("two-links.urdf");
    let name = "package://trocar_fixture/meshes/tetra.stl";
    let want = fixture().join("packages/trocar_fixture/meshes/tetra.stl");
    // A directory that holds the package, or is it.
    assert_eq!(
        resolve(name, &urdf, &[fixture().join("packages")]),
        Some(want.clone())
    );
    assert_eq!(
        resolve(name, &urdf, &[fixture().join("packages/trocar_fixture")]),
        Some(want.clone())
    );
    // Relative to the URDF, and file:// as is.
    assert_eq!(
        resolve("packages/trocar_fixture/meshes/tetra.stl", &urdf, &[]),
        Some(fixture().join("packages/trocar_fixture/meshes/tetra.stl"))
    );
    let abs = format!("file://{}", want.display());
    assert_eq!(resolve(&abs, &urdf, &[]), Some(want));
    assert_eq!(resolve("package://other/x.stl", &urdf, &[fixture()]), None);
    assert_eq!(resolve("package://nopath", &urdf, &[fixture()]), None);
}

#[test]
fn a_robot_file_names_its_urdf_and_a_dh_robot_has_none() {
    let robots = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../workspaces/robots");
    let s = urdf_source(&robots.join("franka-panda-urdf.toml"), None, None)
        .unwrap()
        .unwrap();
    assert_eq!(s.path, robots.join("panda/panda.urdf"));
    assert_eq!(s.base_link.as_deref(), Some("panda_link0"));
    assert_eq!(s.tip_link.as_deref(), Some("panda_hand"));
    assert!(
        urdf_source(&robots.join("schunk-lwa3.toml"), None, None)
            .unwrap()
            .is_none()
    );
}
