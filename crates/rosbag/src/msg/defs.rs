//! Interface definitions: the `.msg` text of each type and the types it uses, from
//! which the `ros2msg` schema (the definition followed by every dependency) is built.

/// One message definition.
#[derive(Debug, serde::Serialize)]
pub struct TypeDef {
    /// `pkg/Type` (without `msg/`).
    pub name: &'static str,
    /// The fields, one per line, as in the `.msg` file.
    pub fields: &'static str,
    /// The message types the fields use.
    pub deps: &'static [&'static TypeDef],
}

const SEPARATOR: &str =
    "================================================================================";

impl TypeDef {
    pub fn ros2_name(&self) -> String {
        match self.name.split_once('/') {
            Some((pkg, ty)) => format!("{pkg}/msg/{ty}"),
            None => self.name.to_owned(),
        }
    }

    /// The definition followed by each dependency once, depth first, as rosbag2 and
    /// Foxglove write `ros2msg` schemas.
    pub fn full_definition(&self) -> String {
        let mut out = self.fields.trim_end().to_owned();
        out.push('\n');
        let mut seen: Vec<&'static str> = Vec::new();
        fn visit(def: &TypeDef, seen: &mut Vec<&'static str>, out: &mut String) {
            for dep in def.deps {
                if seen.contains(&dep.name) {
                    continue;
                }
                seen.push(dep.name);
                out.push_str(SEPARATOR);
                out.push_str("\nMSG: ");
                out.push_str(dep.name);
                out.push('\n');
                out.push_str(dep.fields.trim_end());
                out.push('\n');
                visit(dep, seen, out);
            }
        }
        visit(self, &mut seen, &mut out);
        out
    }
}
