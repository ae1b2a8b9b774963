//! The kinematic chain of a URDF's joints, built from arbitrary joints, then forward
//! kinematics, its Jacobian and inverse kinematics at arbitrary configurations and
//! targets: an error is an answer, a panic or a hang a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use robomem_core::kinematics::{IkConfig, Joint, JointKind, SerialChain, Target};
use robomem_core::Transform;

fn floats(data: &[u8]) -> Vec<f64> {
    data.chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fuzz_target!(|data: &[u8]| {
    if data.is_empty() {
        return;
    }
    let kinds = [
        JointKind::Revolute,
        JointKind::Continuous,
        JointKind::Prismatic,
        JointKind::Fixed,
    ];
    let n = (data[0] as usize % 8) + 1;
    let codes = &data[1..];
    let values = floats(&data[1.min(data.len())..]);
    let mut at = 0;
    let mut next = || {
        let v = values.get(at).copied().unwrap_or(0.5);
        at += 1;
        v
    };
    let mut joints = Vec::new();
    for k in 0..n {
        let kind = kinds[codes.get(k).copied().unwrap_or(0) as usize % kinds.len()];
        let origin = Transform {
            t: [next(), next(), next()],
            q: [next(), next(), next(), next()],
        };
        joints.push(Joint {
            name: format!("j{k}"),
            kind,
            origin,
            axis: [next(), next(), next()],
            lower: next(),
            upper: next(),
        });
    }
    let tool = Transform {
        t: [next(), next(), next()],
        q: [next(), next(), next(), next()],
    };
    let Ok(chain) = SerialChain::new(&joints, tool) else {
        return;
    };
    let q: Vec<f64> = (0..chain.dof()).map(|_| next()).collect();
    let _ = chain.fk(&q);
    let _ = chain.jacobian(&q);
    let target = Target {
        position: [next(), next(), next()],
        orientation: if next() > 0.0 {
            Some([next(), next(), next(), next()])
        } else {
            None
        },
    };
    let cfg = IkConfig {
        max_iter: 50,
        restarts: 1,
        ..IkConfig::default()
    };
    let _ = chain.solve(&target, &q, &cfg);
});
