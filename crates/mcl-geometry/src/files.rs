//! The file-type check of the input readers (`mcl-logs`, `mcl-maps`): they read regular files only, because opening
//! a FIFO blocks until a writer appears and a device such as `/dev/zero` never ends. It lives here, in the lowest
//! crate both readers use.

/// What a file system object is when it is not a regular file, `None` for a regular file.
pub fn irregular_kind(file_type: std::fs::FileType) -> Option<&'static str> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if file_type.is_fifo() {
            return Some("a FIFO");
        }
        if file_type.is_socket() {
            return Some("a socket");
        }
        if file_type.is_char_device() {
            return Some("a character device");
        }
        if file_type.is_block_device() {
            return Some("a block device");
        }
    }
    if file_type.is_dir() {
        Some("a folder")
    } else if file_type.is_file() {
        None
    } else {
        Some("neither a file nor a folder")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regular_files_pass_and_folders_do_not() {
        let dir = std::env::temp_dir();
        assert_eq!(irregular_kind(std::fs::metadata(&dir).unwrap().file_type()), Some("a folder"));
        let file = dir.join(format!("mcl-files-{}", std::process::id()));
        std::fs::write(&file, b"x").unwrap();
        assert_eq!(irregular_kind(std::fs::metadata(&file).unwrap().file_type()), None);
        std::fs::remove_file(&file).unwrap();
        #[cfg(unix)]
        if let Ok(m) = std::fs::metadata("/dev/null") {
            assert_eq!(irregular_kind(m.file_type()), Some("a character device"));
        }
    }
}
