//! Where the pool's table is: a location with an optional pinned version, `path/to/pool`,
//! `file:///abs/pool`, `s3://bucket/pool`, each optionally followed by `@v<version>`.

#[cfg(feature = "delta")]
use url::Url;

use crate::error::{Error, Result};

/// `text` without its `@v<version>` suffix, and the version it pins (`None`: the latest).
pub fn pinned_version(text: &str) -> Result<(&str, Option<u64>)> {
    match text.rsplit_once("@v") {
        Some((base, v)) if !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit()) => {
            let version = v.parse().map_err(|e| Error::Location {
                location: text.to_string(),
                reason: format!("version `{v}`: {e}"),
            })?;
            Ok((base, Some(version)))
        }
        _ => Ok((text, None)),
    }
}

/// The table's URL (a local path made absolute, ending in `/`) and the version `text` pins.
#[cfg(feature = "delta")]
pub fn parse_location(text: &str) -> Result<(Url, Option<u64>)> {
    let bad = |reason: String| Error::Location {
        location: text.to_string(),
        reason,
    };
    let (base, version) = pinned_version(text)?;
    let mut url = if base.contains("://") {
        Url::parse(base).map_err(|e| bad(e.to_string()))?
    } else {
        let abs = std::path::absolute(base).map_err(|e| bad(e.to_string()))?;
        Url::from_directory_path(&abs)
            .map_err(|()| bad(format!("{} is not an absolute path", abs.display())))?
    };
    if !url.path().ends_with('/') {
        let path = format!("{}/", url.path());
        url.set_path(&path);
    }
    Ok((url, version))
}

/// Whether `text` names a Delta table: an object-store URL other than `file://`, or a local
/// directory (or `file://` URL) with a `_delta_log`.
#[cfg(feature = "delta")]
pub fn is_table(text: &str) -> bool {
    match parse_location(text) {
        Ok((url, _)) if url.scheme() == "file" => url
            .to_file_path()
            .is_ok_and(|p| p.join("_delta_log").is_dir()),
        Ok(_) => true,
        Err(_) => false,
    }
}

/// Whether `text` names a Delta table: any URL, or a local directory with a `_delta_log`. A
/// build without the `delta` feature parses no URL; what it calls a table it refuses with
/// [`Error::NotBuilt`] instead of reading it as a directory pool.
#[cfg(not(feature = "delta"))]
pub fn is_table(text: &str) -> bool {
    match pinned_version(text) {
        Ok((base, _)) => {
            base.contains("://") || std::path::Path::new(base).join("_delta_log").is_dir()
        }
        Err(_) => false,
    }
}

/// `Ok` in a build with the `delta` feature; [`Error::NotBuilt`] for `location` in one
/// without, so that a config naming a Delta pool is refused before any work starts.
pub fn ensure_built(location: &str) -> Result<()> {
    if cfg!(feature = "delta") {
        Ok(())
    } else {
        Err(Error::NotBuilt {
            location: location.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_version_suffix_is_split_off_only_when_it_is_a_number() {
        assert_eq!(
            pinned_version("pools/fleet").unwrap(),
            ("pools/fleet", None)
        );
        assert_eq!(
            pinned_version("s3://bucket/fleet@v12").unwrap(),
            ("s3://bucket/fleet", Some(12))
        );
        // Not a version: part of the name.
        assert_eq!(pinned_version("pools/a@vx").unwrap(), ("pools/a@vx", None));
        assert_eq!(pinned_version("pools/a@v").unwrap(), ("pools/a@v", None));
        let err = pinned_version("pools/a@v99999999999999999999").unwrap_err();
        assert!(matches!(err, Error::Location { .. }), "{err}");
    }

    #[test]
    fn a_table_is_a_url_or_a_directory_with_a_delta_log() {
        let dir = tempfile::tempdir().unwrap();
        let location = dir.path().to_str().unwrap().to_string();
        assert!(!is_table(&location));
        std::fs::create_dir(dir.path().join("_delta_log")).unwrap();
        assert!(is_table(&location));
        assert!(is_table(&format!("{location}@v3")));
        assert!(is_table("s3://bucket/fleet"));
    }

    #[cfg(not(feature = "delta"))]
    #[test]
    fn without_the_feature_a_table_is_refused_with_the_build_command() {
        let dir = tempfile::tempdir().unwrap();
        let location = dir.path().to_str().unwrap();
        for err in [
            crate::PoolTable::open(location).unwrap_err(),
            crate::PoolTable::open_or_create(location).unwrap_err(),
            ensure_built(location).unwrap_err(),
        ] {
            assert!(matches!(err, Error::NotBuilt { .. }), "{err}");
            let message = err.to_string();
            assert!(message.starts_with(location), "{message}");
            assert!(message.contains(crate::BUILD_WITH_DELTA), "{message}");
        }
        // Nothing was created.
        assert!(!dir.path().join("_delta_log").exists());
    }

    #[cfg(feature = "delta")]
    #[test]
    fn with_the_feature_a_location_becomes_a_directory_url() {
        ensure_built("pools/fleet").unwrap();
        let (url, version) = parse_location("pools/fleet@v2").unwrap();
        assert_eq!(url.scheme(), "file");
        assert!(url.path().ends_with("/pools/fleet/"), "{url}");
        assert_eq!(version, Some(2));
        let (url, version) = parse_location("s3://bucket/fleet").unwrap();
        assert_eq!(url.as_str(), "s3://bucket/fleet/");
        assert_eq!(version, None);
    }
}
