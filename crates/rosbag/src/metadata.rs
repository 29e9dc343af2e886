//! The storage files a rosbag2 folder's `metadata.yaml` lists.
//!
//! Why only that key, by hand: the reader needs the file list alone, and
//! `metadata.yaml` writes it the one way rosbag2 does (a block sequence under
//! `rosbag2_bagfile_information`), so a YAML library would be a dependency for ten
//! lines.

/// The entries of `relative_file_paths`, in order; `None` when the file has no such key
/// or it holds no entry (the caller then reads the folder's storage files).
pub fn listed_files(yaml: &str) -> Option<Vec<String>> {
    let mut lines = yaml.lines();
    let indent = |l: &str| l.len() - l.trim_start().len();
    let key_indent = loop {
        let line = lines.next()?;
        if let Some(rest) = line.trim_start().strip_prefix("relative_file_paths:") {
            let rest = rest.trim();
            if let Some(inline) = rest.strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
                let files: Vec<String> = inline
                    .split(',')
                    .map(unquote)
                    .filter(|f| !f.is_empty())
                    .collect();
                return (!files.is_empty()).then_some(files);
            }
            break indent(line);
        }
    };
    let mut files = Vec::new();
    for line in lines {
        let trimmed = line.trim_start();
        if trimmed.is_empty() {
            continue;
        }
        match trimmed.strip_prefix("- ") {
            Some(entry) if indent(line) >= key_indent => files.push(unquote(entry)),
            _ => break,
        }
    }
    (!files.is_empty()).then_some(files)
}

/// A scalar without its quotes and surrounding blanks.
fn unquote(s: &str) -> String {
    let s = s.trim();
    let quoted = s.len() >= 2
        && ((s.starts_with('"') && s.ends_with('"')) || (s.starts_with('\'') && s.ends_with('\'')));
    if quoted { &s[1..s.len() - 1] } else { s }.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// As `ros2 bag record` writes it (rosbag2 Humble/Jazzy, two split files).
    #[test]
    fn the_file_list_of_a_recorded_bag() {
        let yaml = "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  \
                    duration:\n    nanoseconds: 1\n  relative_file_paths:\n    - rosbag2_0.mcap\n    \
                    - \"rosbag2_1.mcap\"\n  checksum: ''\n  files:\n    - path: rosbag2_0.mcap\n";
        assert_eq!(
            listed_files(yaml),
            Some(vec!["rosbag2_0.mcap".into(), "rosbag2_1.mcap".into()])
        );
        assert_eq!(
            listed_files("relative_file_paths: [a.mcap, 'b.mcap']\n"),
            Some(vec!["a.mcap".into(), "b.mcap".into()])
        );
        assert_eq!(
            listed_files("rosbag2_bagfile_information:\n  version: 5\n"),
            None
        );
        assert_eq!(listed_files("relative_file_paths:\nfiles: []\n"), None);
    }
}
