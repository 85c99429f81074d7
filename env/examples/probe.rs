use excavator_env::{Plant, PlantParams};
fn main() {
    let mut p = Plant::new(PlantParams::default()).unwrap();
    for i in 0..3 { let r = p.linkage().joint_range(i); println!("range {i}: {:.2} .. {:.2} deg", r[0].to_degrees(), r[1].to_degrees()); }
    for (n, l) in p.stiffness_report() { println!("{n:50} {l:10.1}"); }
    println!("substeps {}", p.substeps());
    let s = p.state().clone(); println!("init {:?}", s.hyd);
    let args: Vec<f64> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let u = [args.get(0).copied().unwrap_or(1.0), args.get(1).copied().unwrap_or(0.0), args.get(2).copied().unwrap_or(0.0)];
    let q0 = p.state().mech.q;
    for k in 0..300 {
        let uu = if k < 20 { [0.0;3] } else { u };
        p.step(&uu).unwrap();
        let s = p.state(); let o = p.outputs(&uu);
        if k % 2 == 0 && k < 60 || k % 20 == 0 {
        println!("t={:.2} dq=({:.3},{:.3},{:.3})deg pP=({:.1},{:.1})bar eps=({:.2},{:.2}) pA={:.1} pB={:.1} x={:.2} qbp={:.1} pnc={:.1} l={:.3}",
          s.time_s, (s.mech.q[0]-q0[0]).to_degrees(), (s.mech.q[1]-q0[1]).to_degrees(), (s.mech.q[2]-q0[2]).to_degrees(),
          s.hyd.p_pump[0]/1e5, s.hyd.p_pump[1]/1e5, s.hyd.displacement[0], s.hyd.displacement[1], s.hyd.p_head[0]/1e5, s.hyd.p_rod[0]/1e5,
          s.pilot.spool[0], o.bypass_flow[0]*60000.0, o.negative_control_pressure[0]/1e5, o.piston[0]);
        }
    }
}
