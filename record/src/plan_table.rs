//! The plan table of an episode: its chain of subgoals as markdown, the active one
//! marked.

use sfco_shared::msg::Subgoal;
use sfco_shared::trace::PlanSource;

/// The plan table of an episode, as last received.
#[derive(Debug, Clone)]
pub(crate) struct PlanDoc {
    pub goal: String,
    pub planner: String,
    pub source: PlanSource,
    pub chain: Vec<Subgoal>,
}

impl PlanDoc {
    /// Markdown: the chain, done subgoals ticked, the active one marked and bold.
    pub fn markdown(&self, active: Option<usize>) -> String {
        let mut md = format!(
            "**goal:** {}  \n**planner:** {} ({:?})\n\n| | # | skill | object | imagined graph |\n|---|---|---|---|---|\n",
            self.goal, self.planner, self.source
        );
        for (i, sg) in self.chain.iter().enumerate() {
            let (mark, b) = match active {
                Some(a) if a == i => ("▶", "**"),
                Some(a) if i > a => ("", ""),
                _ => ("✓", ""),
            };
            md.push_str(&format!(
                "| {mark} | {b}{i}{b} | {b}{}{b} | {b}{}{b} | {} |\n",
                sg.skill,
                sg.object,
                sg.imagined.nodes.join(", ")
            ));
        }
        if active.is_none() {
            md.push_str("\nchain done\n");
        }
        md
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_tables_mark_the_active_subgoal() {
        let sg = |o: &str| Subgoal {
            object: o.into(),
            skill: sfco_shared::msg::Skill::Approach,
            imagined: Default::default(),
        };
        let doc = PlanDoc {
            goal: "sofa".into(),
            planner: "rules".into(),
            source: PlanSource::Cloud,
            chain: vec![sg("door"), sg("table"), sg("sofa")],
        };
        let md = doc.markdown(Some(1));
        assert!(md.contains("| ✓ | 0 | approach | door |"), "{md}");
        assert!(
            md.contains("| ▶ | **1** | **approach** | **table** |"),
            "{md}"
        );
        assert!(md.contains("|  | 2 | approach | sofa |"), "{md}");
        assert!(doc.markdown(None).contains("chain done"));
    }
}
