//! `describe`: the graph, observation layout and action bounds of a task.

use ganglion_common::env::{Env, EnvSpec};
use ganglion_common::policy::{Policy, PolicySpec};
use ganglion_common::robot::{NodeType, collision};
use serde_json::json;

pub fn run(env_spec: EnvSpec, spec: Option<PolicySpec>, as_json: bool) -> anyhow::Result<()> {
    let kind = env_spec.kind;
    let env = env_spec.make();
    let policy = spec
        .map(|s| Policy::for_env(s, &*env))
        .transpose()
        .map_err(|e| anyhow::anyhow!("--policy: {e}"))?;
    if as_json {
        let mut j = to_json(env.as_ref(), env_spec);
        if let Some(p) = &policy {
            j["policy"] = json!({"kind": p.spec.kind.name(), "feature_dim": p.spec.k, "head": p.spec.head.name(), "head_sharing": p.spec.sharing.name()});
            j["params"] = serde_json::to_value(p.counts())?;
        }
        println!("{j}");
        return Ok(());
    }
    let g = env.graph();
    let layout = env.layout();
    println!(
        "{kind}: {} nodes, {} edges, {} actuators, obs_dim {}, dt {} s ({} × {} s), {} steps per episode, {:.4} kg",
        g.num_nodes(),
        g.edges().len(),
        env.action_dim(),
        layout.dim,
        env.dt(),
        env.frame_skip(),
        env.sim_settings().dt,
        env.max_steps(),
        env.robot().model.total_mass()
    );
    if let Some(f) = env_spec.robot_file() {
        println!("robot {} (defaults: {})", f.path, f.preset.name());
    }
    let pairs = collision_labels(env.as_ref());
    println!(
        "{} geom pairs may touch (MuJoCo's contype/conaffinity and weld filter){}",
        pairs.len(),
        if pairs.len() <= 12 {
            format!(
                ": {}",
                pairs
                    .iter()
                    .map(|[a, b]| format!("{a}–{b}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        } else {
            "; --json lists them".into()
        }
    );
    println!(
        "observation set {}: {}",
        env_spec.obs,
        env_spec.obs.describe(kind)
    );
    let others: Vec<&str> = kind.obs_sets().iter().map(|o| o.name()).collect();
    println!("(sets of {kind}: {}; choose with --obs)", others.join(", "));
    println!(
        "\n{:>4}  {:<24} {:<6} {:>6} {:>6}  {:<7} fields",
        "node", "name", "type", "offset", "width", "action"
    );
    for (node, slice) in g.nodes().iter().zip(&layout.nodes) {
        let fields: Vec<String> = slice
            .fields
            .iter()
            .map(|(n, w)| format!("{n}:{w}"))
            .collect();
        let action = node.actuator.map_or("-".to_string(), |a| {
            format!("{a} [{}, {}]", env.action_low()[a], env.action_high()[a])
        });
        println!(
            "{:>4}  {:<24} {:<6} {:>6} {:>6}  {:<7} {}",
            slice.node.0,
            node.name,
            node.ty.name(),
            slice.offset,
            slice.width,
            action,
            fields.join(" ")
        );
    }
    let edges: Vec<String> = g
        .edges()
        .iter()
        .map(|(a, b)| format!("{}-{}", a.0, b.0))
        .collect();
    println!("\nedges: {}", edges.join(" "));
    println!(
        "padded widths: root {}, joint {}",
        layout.type_width(NodeType::Root),
        layout.type_width(NodeType::Joint)
    );
    if let Some(p) = &policy {
        let c = p.counts();
        println!(
            "\n{} k={} head={} ({}): {} parameters ({} policy): encoder {}, propagation {}, heads {}, log_std {}, value {}",
            p.spec.kind,
            p.spec.k,
            p.spec.head.name(),
            p.spec.sharing.name(),
            c.total,
            c.policy_total,
            c.encoder,
            c.propagation,
            c.heads,
            c.log_std,
            c.value
        );
    }
    Ok(())
}

/// The geom pairs MuJoCo's filter lets touch, each as two names (`name`, else `BODY#i`).
fn collision_labels(env: &dyn Env) -> Vec<[String; 2]> {
    let model = &env.robot().model;
    collision::collision_pairs(model)
        .into_iter()
        .map(|(a, b)| {
            [
                collision::geom_label(model, a),
                collision::geom_label(model, b),
            ]
        })
        .collect()
}

fn to_json(env: &dyn Env, env_spec: EnvSpec) -> serde_json::Value {
    let model = &env.robot().model;
    let bodies: Vec<_> = (1..model.bodies.len())
        .map(|b| json!({"name": model.bodies[b].name, "mass": model.body_mass(b)}))
        .collect();
    let g = env.graph();
    let layout = env.layout();
    let nodes: Vec<_> = g
        .nodes()
        .iter()
        .zip(&layout.nodes)
        .map(|(n, s)| {
            json!({
                "name": n.name,
                "type": n.ty.name(),
                "obs_offset": s.offset,
                "obs_width": s.width,
                "fields": s.fields.iter().map(|(f, w)| json!([f, w])).collect::<Vec<_>>(),
                "actuator": n.actuator,
            })
        })
        .collect();
    json!({
        "env": env.kind().name(),
        "obs": env.obs_set().name(),
        "obs_description": env.obs_set().describe(env.kind()),
        "obs_sets": env.kind().obs_sets().iter().map(|o| o.name()).collect::<Vec<_>>(),
        "nodes": nodes,
        "edges": g.edges().iter().map(|(a, b)| [a.0, b.0]).collect::<Vec<_>>(),
        "actuators": env.action_dim(),
        "obs_dim": layout.dim,
        "type_widths": {
            "root": layout.type_width(NodeType::Root),
            "joint": layout.type_width(NodeType::Joint),
        },
        "action_low": env.action_low(),
        "action_high": env.action_high(),
        "dt": env.dt(),
        "frame_skip": env.frame_skip(),
        "max_steps": env.max_steps(),
        "timestep": model.timestep,
        "robot": env_spec.robot_file().map(|f| f.path.clone()),
        "preset": env_spec.robot_file().map(|f| f.preset.name()),
        "total_mass": model.total_mass(),
        "bodies": bodies,
        "collision_pairs": collision_labels(env),
    })
}
