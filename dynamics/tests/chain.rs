//! The serial-chain dynamics against identities and against the analytic planar arm.

use dynamics::{ChainSpec, Manipulator, Matrix, Planar2, SerialChain, UrdfError, Vector};
use proptest::prelude::*;

/// The paper's arm as a URDF: joint axes along z, gravity along −z (so, as in the paper, no
/// gravity torque). ZZ1R = ZZ1 + m2 L² (the paper's regrouped parameter), so link 1 carries
/// izz = ZZ1R − m2 L²; link 2's first moments MX2, MY2 are m2 · com.
fn planar_urdf(p: &Planar2, m2: f64) -> String {
    let [zz1r, zz2, mx2, my2, fv1, fc1, fv2, fc2] = p.x;
    let l = p.l;
    let (cx, cy) = (mx2 / m2, my2 / m2);
    let izz2 = zz2 - m2 * (cx * cx + cy * cy);
    let izz1 = zz1r - m2 * l * l;
    // Disk-like links (ixx = iyy = 0.6 izz): physical, and irrelevant about z-axes.
    let (ix1, ix2) = (0.6 * izz1, 0.6 * izz2);
    format!(
        r#"<robot name="planar2">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="10"/>
    <dynamics damping="{fv1}" friction="{fc1}"/></joint>
  <link name="l1"><inertial><mass value="1.5"/><origin xyz="0 0 0"/>
    <inertia ixx="{ix1}" ixy="0" ixz="0" iyy="{ix1}" iyz="0" izz="{izz1}"/></inertial></link>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="{l} 0 0"/><axis xyz="0 0 1"/>
    <dynamics damping="{fv2}" friction="{fc2}"/></joint>
  <link name="l2"><inertial><mass value="{m2}"/><origin xyz="{cx} {cy} 0"/>
    <inertia ixx="{ix2}" ixy="0" ixz="0" iyy="{ix2}" iyz="0" izz="{izz2}"/></inertial></link>
</robot>"#
    )
}

/// A spatial 3-joint arm with tilted joints, offsets, off-diagonal inertias, a fixed flange and
/// friction: nothing lines up, so every term of the algorithms is exercised.
const ARM3: &str = r#"<robot name="arm3">
  <link name="world"/>
  <joint name="mount" type="fixed"><parent link="world"/><child link="base"/><origin xyz="0 0 0.1" rpy="0 0 0.3"/></joint>
  <link name="base"><inertial><mass value="9"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <dynamics damping="0.2" friction="0.1"/></joint>
  <link name="a"><inertial><origin xyz="0.01 0.02 0.1" rpy="0.1 0 0"/><mass value="3.2"/>
    <inertia ixx="0.05" ixy="0.001" ixz="0.002" iyy="0.06" iyz="0.003" izz="0.03"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.05 0 0.2" rpy="1.5707963 0 0.2"/><axis xyz="0 0.6 0.8"/>
    <dynamics damping="0.1"/></joint>
  <link name="b"><inertial><origin xyz="0.2 0.01 0"/><mass value="2.1"/>
    <inertia ixx="0.01" ixy="0" ixz="0.001" iyy="0.04" iyz="0" izz="0.04"/></inertial></link>
  <joint name="j3" type="continuous"><parent link="b"/><child link="c"/><origin xyz="0.4 0 0.02" rpy="0 0.3 0"/><axis xyz="1 0 0"/></joint>
  <link name="c"><inertial><origin xyz="0.15 0 0.01"/><mass value="1.3"/>
    <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.012"/></inertial></link>
  <joint name="flange" type="fixed"><parent link="c"/><child link="tool"/><origin xyz="0.3 0 0" rpy="0 0.5 0"/></joint>
  <link name="tool"><inertial><origin xyz="0.02 0 0"/><mass value="0.4"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial></link>
</robot>"#;

fn arm3() -> SerialChain<3> {
    ChainSpec::parse(ARM3)
        .unwrap()
        .build::<3>([0.0, 0.0, -9.81])
        .unwrap()
}

fn v3(a: f64, b: f64, c: f64) -> Vector<3> {
    Vector::<3>::new(a, b, c)
}

#[test]
fn the_paper_arm_as_a_urdf_is_planar2_to_1e_12() {
    let p = Planar2::default();
    let chain = ChainSpec::parse(&planar_urdf(&p, 1.0))
        .unwrap()
        .build::<2>([0.0, 0.0, -9.81])
        .unwrap();
    for k in 0..50 {
        let t = k as f64 * 0.37;
        let q = Vector::<2>::new(1.3 * t.sin() + 0.2, 2.0 * (0.7 * t).cos());
        let qd = Vector::<2>::new(1.5 * (1.1 * t).cos(), -0.8 * t.sin());
        let tau = Vector::<2>::new(3.0 * t.cos(), -1.0);
        let dm = (chain.mass(&q) - p.mass(&q)).abs().max();
        let dn = (chain.n_vec(&q, &qd) - p.n_vec(&q, &qd)).abs().max();
        let df = (chain.forward(&q, &qd, &tau) - p.forward(&q, &qd, &tau))
            .abs()
            .max();
        assert!(
            dm < 1e-12 && dn < 1e-12 && df < 1e-11,
            "q {q:?}: ΔM {dm:e} ΔN {dn:e} Δq̈ {df:e}"
        );
    }
}

#[test]
fn crba_equals_rnea_with_unit_accelerations() {
    let c = arm3();
    let q = v3(0.3, -1.1, 2.0);
    let m = c.crba(&q);
    let z = Vector::<3>::zeros();
    let g = c.rnea(&q, &z, &z);
    for j in 0..3 {
        let mut e = z;
        e[j] = 1.0;
        let col = c.rnea(&q, &z, &e) - g;
        let d = (col - m.column(j)).abs().max();
        assert!(d < 1e-12, "column {j}: {d:e}\n{m}\n{col}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn m_is_spd_and_mdot_minus_2c_is_skew(
        q1 in -3.0..3.0f64, q2 in -3.0..3.0f64, q3 in -3.0..3.0f64,
        v1 in -2.0..2.0f64, v2 in -2.0..2.0f64, v3_ in -2.0..2.0f64,
    ) {
        let c = arm3();
        let (q, qd) = (v3(q1, q2, q3), v3(v1, v2, v3_));
        let m = c.crba(&q);
        prop_assert!((m - m.transpose()).abs().max() < 1e-12);
        prop_assert!(m.symmetric_eigenvalues().min() > 0.0);
        // C from Christoffel symbols of M (finite differences) must reproduce the RNEA's
        // velocity terms: an independent check of both algorithms.
        let cm = c.christoffel_c(&q, &qd);
        let z = Vector::<3>::zeros();
        let bias = c.rnea(&q, &qd, &z) - c.rnea(&q, &z, &z);
        prop_assert!((cm * qd - bias).abs().max() < 1e-6, "{} vs {}", cm * qd, bias);
        // Ṁ along q̇ by central differences; Ṁ − 2C is skew.
        let h = 1e-6;
        let mdot: Matrix<3> = (c.crba(&(q + qd * h)) - c.crba(&(q - qd * h))) / (2.0 * h);
        let s = mdot - cm * 2.0;
        prop_assert!((s + s.transpose()).abs().max() < 1e-6, "{s}");
    }
}

#[test]
fn energy_is_conserved_without_friction_and_torque_over_a_second() {
    let mut c = arm3();
    for l in c.links.iter_mut() {
        (l.damping, l.friction) = (0.0, 0.0);
    }
    let (mut q, mut qd) = (v3(0.4, -0.7, 1.2), v3(0.5, -0.3, 0.8));
    let energy = |q: &Vector<3>, qd: &Vector<3>| c.kinetic_energy(q, qd) + c.potential_energy(q);
    let e0 = energy(&q, &qd);
    let (dt, z) = (1e-4, Vector::<3>::zeros());
    for _ in 0..10_000 {
        let f = |q: &Vector<3>, v: &Vector<3>| c.forward(q, v, &z);
        let (a1,) = (f(&q, &qd),);
        let a2 = f(&(q + qd * (dt / 2.0)), &(qd + a1 * (dt / 2.0)));
        let a3 = f(
            &(q + (qd + a1 * (dt / 2.0)) * (dt / 2.0)),
            &(qd + a2 * (dt / 2.0)),
        );
        let a4 = f(&(q + (qd + a2 * (dt / 2.0)) * dt), &(qd + a3 * dt));
        let v2 = qd + a1 * (dt / 2.0);
        let v3_ = qd + a2 * (dt / 2.0);
        let v4 = qd + a3 * dt;
        q += (qd + v2 * 2.0 + v3_ * 2.0 + v4) * (dt / 6.0);
        qd += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (dt / 6.0);
    }
    let e1 = energy(&q, &qd);
    assert!((e1 - e0).abs() < 1e-8 * e0.abs().max(1.0), "E {e0} → {e1}");
}

#[test]
fn with_friction_the_energy_lost_is_the_work_of_friction() {
    let c = arm3();
    let (mut q, mut qd) = (v3(0.4, -0.7, 1.2), v3(0.5, -0.3, 0.8));
    let energy = |q: &Vector<3>, qd: &Vector<3>| c.kinetic_energy(q, qd) + c.potential_energy(q);
    let e0 = energy(&q, &qd);
    let (dt, z) = (1e-4, Vector::<3>::zeros());
    let mut work = 0.0;
    for _ in 0..10_000 {
        // Dissipated power −q̇ᵀτf, by the trapezoid rule over each step.
        let p0 = -qd.dot(&c.friction(&qd));
        let a1 = c.forward(&q, &qd, &z);
        let a2 = c.forward(&(q + qd * (dt / 2.0)), &(qd + a1 * (dt / 2.0)), &z);
        let a3 = c.forward(
            &(q + (qd + a1 * (dt / 2.0)) * (dt / 2.0)),
            &(qd + a2 * (dt / 2.0)),
            &z,
        );
        let a4 = c.forward(&(q + (qd + a2 * (dt / 2.0)) * dt), &(qd + a3 * dt), &z);
        let (v2, v3_, v4) = (qd + a1 * (dt / 2.0), qd + a2 * (dt / 2.0), qd + a3 * dt);
        q += (qd + v2 * 2.0 + v3_ * 2.0 + v4) * (dt / 6.0);
        qd += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (dt / 6.0);
        work += 0.5 * (p0 - qd.dot(&c.friction(&qd))) * dt;
    }
    let e1 = energy(&q, &qd);
    assert!(work < -1e-3, "friction did work {work}");
    // Coulomb friction switches sign at q̇ = 0, where the trapezoid rule is first order.
    assert!(
        (e1 - e0 - work).abs() < 2e-3 * work.abs(),
        "ΔE {} vs W {work}",
        e1 - e0
    );
}

#[test]
fn a_fixed_flange_is_the_same_as_its_mass_merged_into_the_last_link() {
    // Without the tool link, the payload parameters carry the same mass at the same place.
    let no_tool = ARM3.replace(
        r#"<joint name="flange" type="fixed"><parent link="c"/><child link="tool"/><origin xyz="0.3 0 0" rpy="0 0.5 0"/></joint>"#,
        "",
    );
    let no_tool = no_tool.replace(
        r#"<link name="tool"><inertial><origin xyz="0.02 0 0"/><mass value="0.4"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial></link>"#,
        "",
    );
    let mut c = ChainSpec::parse(&no_tool)
        .unwrap()
        .build::<3>([0.0, 0.0, -9.81])
        .unwrap();
    // The tool's COM: 0.3 m along x, then 0.02 m along the x of a frame pitched 0.5 rad.
    let (s, co) = (0.5f64.sin(), 0.5f64.cos());
    let com = [0.3 + 0.02 * co, 0.0, -0.02 * s];
    // Its inertia diag(0.001, 0.002, 0.002) turned by the pitch: R diag Rᵀ.
    let (a, b) = (0.001, 0.002);
    let ixx = a * co * co + b * s * s;
    let izz = a * s * s + b * co * co;
    // R_y = [c 0 s; 0 1 0; −s 0 c]: (R D Rᵀ)_xz = c·a·(−s) + s·b·c.
    let ixz = (b - a) * s * co;
    let params = [0.4, com[0], com[1], com[2], ixx, b, izz, 0.0, ixz, 0.0];
    for (i, v) in params.iter().enumerate() {
        c.set_param_unchecked(i, *v);
    }
    c.validate().unwrap();
    let with_tool = arm3();
    let q = v3(0.2, 0.9, -1.4);
    let qd = v3(-0.3, 0.4, 1.0);
    assert!((c.mass(&q) - with_tool.mass(&q)).abs().max() < 1e-12);
    assert!((c.n_vec(&q, &qd) - with_tool.n_vec(&q, &qd)).abs().max() < 1e-12);
}

#[test]
fn urdf_edge_cases_are_refused_or_read_as_the_format_says() {
    // A prismatic joint in the chain is a joint of the chain.
    let pris = ChainSpec::parse(&ARM3.replace(
        r#"name="j2" type="revolute""#,
        r#"name="j2" type="prismatic""#,
    ))
    .unwrap();
    assert_eq!(pris.links[1].kind, dynamics::JointKind::Prismatic);
    // A floating joint in the chain is refused by name.
    let e = ChainSpec::parse(&ARM3.replace(
        r#"name="j2" type="revolute""#,
        r#"name="j2" type="floating""#,
    ))
    .unwrap_err();
    assert!(
        matches!(&e, UrdfError::JointType { joint, kind } if joint == "j2" && kind == "floating"),
        "{e}"
    );
    // A branch after the first joint ends the chain there (two subtrees that move): j3 and
    // side are locked at 0, and c, tool and s are merged into b.
    let branch = ARM3.replace(
        "</robot>",
        r#"<joint name="side" type="revolute"><parent link="b"/><child link="s"/><axis xyz="0 0 1"/></joint>
  <link name="s"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link></robot>"#,
    );
    let b = ChainSpec::parse(&branch).unwrap();
    assert_eq!(b.joint_names, ["j1", "j2"]);
    assert_eq!(b.tip, "b");
    let locked: Vec<(&str, f64)> = b
        .locked
        .iter()
        .map(|l| (l.name.as_str(), l.value))
        .collect();
    assert_eq!(locked, [("j3", 0.0), ("side", 0.0)]);
    assert!((b.links[1].body.mass - (2.1 + 1.3 + 0.4 + 1.0)).abs() < 1e-12);
    // An unknown tip and a lock of a joint the file does not have are refused by name.
    let e = ChainSpec::parse_with(
        ARM3,
        &dynamics::ChainOptions {
            tip: Some("nowhere".into()),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(&e, UrdfError::UnknownTip { tip, .. } if tip == "nowhere"),
        "{e}"
    );
    let e = ChainSpec::parse_with(
        ARM3,
        &dynamics::ChainOptions {
            lock: [("j9".to_string(), 0.0)].into(),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(&e, UrdfError::UnknownLock { joint, .. } if joint == "j9"),
        "{e}"
    );
    // NaN in a file, named.
    let e = ChainSpec::parse(&ARM3.replace(r#"<mass value="2.1"/>"#, r#"<mass value="NaN"/>"#))
        .unwrap_err();
    assert!(
        e.to_string().contains("\"b\"") && e.to_string().contains("NaN"),
        "{e}"
    );
    // An inertia that violates the triangle inequality (izz > ixx + iyy) by far is refused
    // with the amount: izz 0.5 against 0.016 is 96.8 % of izz over.
    let e = ChainSpec::parse(&ARM3.replace(
        r#"iyy="0.012" iyz="0" izz="0.012""#,
        r#"iyy="0.012" iyz="0" izz="0.5""#,
    ))
    .unwrap_err();
    assert!(
        e.to_string().contains("triangle") && e.to_string().contains("96.8 %"),
        "{e}"
    );
    // By a little (izz 0.0161 against 0.016: 0.62 %), it is used as given, with a warning.
    let w = ChainSpec::parse(&ARM3.replace(
        r#"iyy="0.012" iyz="0" izz="0.012""#,
        r#"iyy="0.012" iyz="0" izz="0.0161""#,
    ))
    .unwrap();
    assert!(
        w.warnings
            .iter()
            .any(|x| x.contains("\"c\"") && x.contains("0.62 %")),
        "{:?}",
        w.warnings
    );
    // By 13.5 % (PyBullet's xArm6 link3: moments 7.3062e-3, 4.2997e-3, 2.0231e-3 as diagonal):
    // still used, with the amount in the warning.
    let w = ChainSpec::parse(&ARM3.replace(
        r#"ixx="0.004" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.012""#,
        r#"ixx="0.0020231" ixy="0" ixz="0" iyy="0.0042997" iyz="0" izz="0.0073062""#,
    ))
    .unwrap();
    assert!(
        w.warnings
            .iter()
            .any(|x| x.contains("\"c\"") && x.contains("13.46 %")),
        "{:?}",
        w.warnings
    );
    // Not positive semi-definite: refused, naming the link.
    let e = ChainSpec::parse(&ARM3.replace(
        r#"ixx="0.004" ixy="0" ixz="0""#,
        r#"ixx="-0.004" ixy="0" ixz="0""#,
    ))
    .unwrap_err();
    assert!(
        e.to_string().contains("\"c\"") && e.to_string().contains("semi-definite"),
        "{e}"
    );
    // A missing <inertial> is zero mass: the link moves nothing, the chain still works if its
    // joint moves something further out.
    let bare = ARM3.replace(
        r#"<link name="b"><inertial><origin xyz="0.2 0.01 0"/><mass value="2.1"/>
    <inertia ixx="0.01" ixy="0" ixz="0.001" iyy="0.04" iyz="0" izz="0.04"/></inertial></link>"#,
        r#"<link name="b"/>"#,
    );
    let spec = ChainSpec::parse(&bare).unwrap();
    assert_eq!(spec.links[1].body.mass, 0.0);
    assert_eq!(spec.joint_names, ["j1", "j2", "j3"]);
    let c = spec.build::<3>([0.0, 0.0, -9.81]).unwrap();
    assert!(c.crba(&v3(0.1, 0.2, 0.3)).symmetric_eigenvalues().min() > 0.0);
    // The wrong joint count for the build.
    assert!(matches!(
        spec.build::<2>([0.0; 3]),
        Err(UrdfError::JointCount {
            expected: 2,
            got: 3
        })
    ));
    // Continuous joints are joints: arm3's j3 is one.
    assert_eq!(ChainSpec::parse(ARM3).unwrap().joints(), 3);
}

#[test]
fn payload_parameters_are_validated_as_physical() {
    let c = arm3();
    let idx = |n: &str| c.param_index(n).unwrap();
    let mut p = c;
    p.set_param_unchecked(idx("payload.mass"), -1.0);
    assert!(p.validate().unwrap_err().to_string().contains("mass"));
    let mut p = c;
    p.set_param_unchecked(idx("payload.mass"), 2.0);
    p.set_param_unchecked(idx("payload.ixx"), 0.01);
    p.set_param_unchecked(idx("payload.iyy"), 0.01);
    p.set_param_unchecked(idx("payload.izz"), 0.05);
    assert!(p.validate().unwrap_err().to_string().contains("triangle"));
    p.set_param_unchecked(idx("payload.izz"), 0.015);
    p.validate().unwrap();
    // The payload changes M.
    let q = v3(0.0, 0.5, 0.5);
    assert!(p.mass(&q)[(0, 0)] > c.mass(&q)[(0, 0)] + 0.1);
}

#[test]
fn the_shipped_models_load_validate_and_hang_under_gravity() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("models");
    let load = |f: &str| ChainSpec::from_file(&dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    let (a3, ur5, panda) = (load("arm3.urdf"), load("ur5.urdf"), load("panda.urdf"));
    assert_eq!((a3.joints(), ur5.joints(), panda.joints()), (3, 6, 7));
    let g = [0.0, 0.0, -9.81];
    let (a3, ur5, panda) = (
        a3.build::<3>(g).unwrap(),
        ur5.build::<6>(g).unwrap(),
        panda.build::<7>(g).unwrap(),
    );
    // Gravity torques at a bent posture are of the size such arms need (tens of N·m at the
    // UR5's shoulder, a few at the Panda's), and M is SPD.
    let q6 = Vector::<6>::new(0.0, -1.0, 1.0, 0.0, 0.5, 0.0);
    let g6 = ur5.gravity(&q6);
    assert!(g6[1].abs() > 10.0 && g6[1].abs() < 200.0, "{g6}");
    assert!(ur5.crba(&q6).symmetric_eigenvalues().min() > 0.0);
    let q7 = Vector::<7>::from_column_slice(&[0.0, 0.5, 0.0, -1.5, 0.0, 1.8, 0.7]);
    let g7 = panda.gravity(&q7);
    assert!(g7[1].abs() > 1.0 && g7[1].abs() < 100.0, "{g7}");
    assert!(panda.crba(&q7).symmetric_eigenvalues().min() > 0.0);
    let q3 = Vector::<3>::new(0.0, -1.0, 1.0);
    assert!(a3.gravity(&q3)[1].abs() > 10.0);
}

/// ARM3 with j2 prismatic and an armature on every joint: the algorithms' other branch.
fn arm3_prismatic() -> SerialChain<3> {
    ChainSpec::parse_with(
        &ARM3.replace(
            r#"name="j2" type="revolute""#,
            r#"name="j2" type="prismatic""#,
        ),
        &dynamics::ChainOptions {
            armature: dynamics::Armature::PerJoint(vec![0.1, 0.3, 0.02]),
            ..Default::default()
        },
    )
    .unwrap()
    .build::<3>([0.0, 0.0, -9.81])
    .unwrap()
}

#[test]
fn a_prismatic_joint_and_armature_keep_the_identities() {
    let c = arm3_prismatic();
    let q = v3(0.3, 0.12, 2.0);
    let qd = v3(-0.4, 0.3, 1.1);
    let m = c.crba(&q);
    let z = Vector::<3>::zeros();
    let g = c.rnea(&q, &z, &z);
    // M's columns are RNEA's answers to unit accelerations (armature included on both sides).
    for j in 0..3 {
        let mut e = z;
        e[j] = 1.0;
        let col = c.rnea(&q, &z, &e) - g;
        assert!((col - m.column(j)).abs().max() < 1e-12, "column {j}");
    }
    // The armature is on the diagonal only: without it M differs by exactly diag(0.1, 0.3, 0.02).
    let mut bare = c;
    for l in bare.links.iter_mut() {
        l.armature = 0.0;
    }
    let d = m - bare.crba(&q);
    assert!(
        (d - Matrix::<3>::from_diagonal(&v3(0.1, 0.3, 0.02)))
            .abs()
            .max()
            < 1e-15
    );
    // The velocity terms of the RNEA equal C q̇ from M's Christoffel symbols, and Ṁ − 2C is skew.
    let cm = c.christoffel_c(&q, &qd);
    let bias = c.rnea(&q, &qd, &z) - g;
    assert!(
        (cm * qd - bias).abs().max() < 1e-6,
        "{} vs {}",
        cm * qd,
        bias
    );
    let h = 1e-6;
    let mdot = (c.crba(&(q + qd * h)) - c.crba(&(q - qd * h))) / (2.0 * h);
    let s = mdot - cm * 2.0;
    assert!((s + s.transpose()).abs().max() < 1e-6);
    // Sliding the joint moves the centre of mass of the bodies beyond it along its axis.
    let c0 = c.com_positions(&v3(0.3, 0.0, 2.0));
    let c1 = c.com_positions(&v3(0.3, 0.1, 2.0));
    assert!(((c1[2] - c0[2]).norm() - 0.1).abs() < 1e-12);
    assert!(((c1[1] - c0[1]).norm() - 0.1).abs() < 1e-12);
    assert!((c1[0] - c0[0]).norm() < 1e-15);
}

#[test]
fn a_thirty_joint_tree_reduces_to_the_arm_with_the_hand_and_the_mast_locked() {
    let spec = ChainSpec::parse(&dynamics::urdf::testing::tree30()).unwrap();
    let arm: Vec<String> = (1..=7).map(|i| format!("arm_j{i}")).collect();
    assert_eq!(spec.joint_names, arm);
    assert_eq!(spec.tip, "arm7");
    // 3 mast joints and 20 finger joints, each at 0 (inside its limits −2..2).
    assert_eq!(spec.locked.len(), 23);
    assert!(spec
        .locked
        .iter()
        .all(|l| l.value == 0.0 && l.how == "default"));
    // The last body carries the palm and the twenty finger links: 2 + 0.5 + 20 · 0.02 kg.
    let last = spec.bodies.last().unwrap();
    assert_eq!(last.links.len(), 22);
    assert!((last.mass_kg - 2.9).abs() < 1e-12, "{}", last.mass_kg);
    // The mast never moves: its links are the base's.
    assert_eq!(spec.bodies[0].links, ["base", "mast1", "mast2", "mast3"]);
    assert!(spec
        .warnings
        .iter()
        .any(|w| w.contains("branches into 2 subtrees")));
}
