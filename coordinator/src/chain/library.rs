//! The chain's program library: every version any site made, merged by
//! union. A version is immutable, so one made at two sites with the same
//! content is one version; with different content (two sites each made
//! "version 3" while cut off from each other) both are kept as siblings,
//! each with its provenance, and reported as a conflict for an admin.

use std::collections::BTreeMap;

use protocol::messages::site_to_site::{LibraryFingerprint, VersionDigest};
use protocol::{ProgramId, ShelfProgram, StoreId};
use sha2::{Digest, Sha256};

/// One site's copy of a program version, named by its content.
#[derive(Debug, Clone, PartialEq)]
pub struct Sibling {
    pub program: ShelfProgram,
    /// SHA-256 of the version's wire encoding: equal content, equal digest.
    pub digest: [u8; 32],
}

impl Sibling {
    pub fn new(program: ShelfProgram) -> Self {
        let digest = Sha256::digest(protocol::wire::encode(&program)).into();
        Sibling { program, digest }
    }

    /// The site that made it (the store it was taught in).
    pub fn origin(&self) -> &StoreId {
        &self.program.provenance.store
    }
}

/// What a merge did with one version.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Merged {
    /// A version this site did not have.
    New,
    /// Already held, with the same content (a repeat, or the same version
    /// from another route): nothing changes.
    Known,
    /// The same program and version with other content: kept beside the
    /// one(s) held, a conflict.
    Sibling,
}

/// Two or more different versions under one program and version number.
#[derive(Debug, Clone, PartialEq)]
pub struct Conflict {
    pub program: ProgramId,
    pub version: u32,
    /// The sites that made each sibling, in digest order.
    pub origins: Vec<StoreId>,
}

/// Every version the chain knows, siblings included.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ChainLibrary {
    /// By program and version; siblings sorted by digest, so two libraries
    /// with the same versions are equal whatever the order they came in.
    versions: BTreeMap<(ProgramId, u32), Vec<Sibling>>,
}

impl ChainLibrary {
    /// Adds one version (idempotent).
    pub fn insert(&mut self, program: ShelfProgram) -> Merged {
        let sibling = Sibling::new(program);
        let held = self.versions.entry((sibling.program.id.clone(), sibling.program.version)).or_default();
        match held.binary_search_by(|s| s.digest.cmp(&sibling.digest)) {
            Ok(_) => Merged::Known,
            Err(at) => {
                let outcome = if held.is_empty() { Merged::New } else { Merged::Sibling };
                held.insert(at, sibling);
                outcome
            }
        }
    }

    /// Adds everything `other` holds: a union, so the order of merges and
    /// repeats of one do not matter.
    pub fn merge(&mut self, other: &ChainLibrary) -> Vec<Merged> {
        other.siblings().map(|s| self.insert(s.program.clone())).collect()
    }

    /// Every version held, siblings included, by program and version.
    pub fn siblings(&self) -> impl Iterator<Item = &Sibling> {
        self.versions.values().flatten()
    }

    /// Versions under which two or more siblings are held.
    pub fn conflicts(&self) -> Vec<Conflict> {
        self.versions
            .iter()
            .filter(|(_, held)| held.len() > 1)
            .map(|((program, version), held)| Conflict {
                program: program.clone(),
                version: *version,
                origins: held.iter().map(|s| s.origin().clone()).collect(),
            })
            .collect()
    }

    /// The newest version of each program, for the prior and for robots:
    /// among siblings of the newest version, the one of the earliest
    /// teaching (then the smallest digest), the same choice at every site.
    pub fn newest(&self) -> Vec<&ShelfProgram> {
        let mut newest: BTreeMap<&ProgramId, &Sibling> = BTreeMap::new();
        for ((id, _), held) in &self.versions {
            // Versions of one program come in ascending order: the last wins.
            let pick = held.iter().min_by_key(|s| (s.program.provenance.taught_at_ms, s.digest)).expect("a held version has a sibling");
            newest.insert(id, pick);
        }
        newest.into_values().map(|s| &s.program).collect()
    }

    /// Every version held, as digests, in program, version and digest order.
    pub fn index(&self) -> Vec<VersionDigest> {
        self.siblings().map(|s| VersionDigest { program: s.program.id.clone(), version: s.program.version, digest: s.digest }).collect()
    }

    /// The library in 36 bytes: equal libraries, equal fingerprints.
    pub fn fingerprint(&self) -> LibraryFingerprint {
        let mut hash = Sha256::new();
        for sibling in self.siblings() {
            hash.update(sibling.digest);
        }
        LibraryFingerprint { versions: self.len() as u32, digest: hash.finalize().into() }
    }

    /// Whether the version named by `entry` is held.
    pub fn holds(&self, entry: &VersionDigest) -> bool {
        self.versions.get(&(entry.program.clone(), entry.version)).is_some_and(|held| held.iter().any(|s| s.digest == entry.digest))
    }

    /// The version `entry` names, if held.
    pub fn get(&self, entry: &VersionDigest) -> Option<&ShelfProgram> {
        let held = self.versions.get(&(entry.program.clone(), entry.version))?;
        held.iter().find(|s| s.digest == entry.digest).map(|s| &s.program)
    }

    /// How many contents are held under this program and version.
    pub fn contents(&self, program: &ProgramId, version: u32) -> usize {
        self.versions.get(&(program.clone(), version)).map_or(0, Vec::len)
    }

    /// Whether any content is held under this program and version.
    pub fn has_version(&self, program: &ProgramId, version: u32) -> bool {
        self.versions.contains_key(&(program.clone(), version))
    }

    /// Versions held, siblings counted.
    pub fn len(&self) -> usize {
        self.versions.values().map(Vec::len).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.versions.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn version(id: &str, version: u32, store: &str, columns: u8) -> ShelfProgram {
        let mut p = protocol::samples::cereal_boxes_program();
        p.id = ProgramId::new(id).unwrap();
        p.version = version;
        p.provenance.store = StoreId::new(store).unwrap();
        p.provenance.taught_at_ms = 1_000 + u64::from(columns);
        p.goal.columns = columns;
        p
    }

    #[test]
    fn one_version_made_at_two_sites_while_cut_off_is_kept_twice_and_named() {
        let mut a = ChainLibrary::default();
        let mut b = ChainLibrary::default();
        assert_eq!(a.insert(version("cereal", 1, "store-a", 3)), Merged::New);
        assert_eq!(b.merge(&a), vec![Merged::New]);
        // The link is down: each site makes its own version 2.
        a.insert(version("cereal", 2, "store-a", 4));
        b.insert(version("cereal", 2, "store-b", 5));
        // Back up: each sends what it holds.
        let from_b = b.clone();
        assert_eq!(b.merge(&a), vec![Merged::Known, Merged::Sibling]);
        assert_eq!(a.merge(&from_b), vec![Merged::Known, Merged::Sibling]);
        assert_eq!(a, b);
        assert_eq!(a.len(), 3);
        let conflicts = a.conflicts();
        assert_eq!(conflicts.len(), 1);
        assert_eq!((conflicts[0].program.as_str(), conflicts[0].version), ("cereal", 2));
        let mut origins: Vec<&str> = conflicts[0].origins.iter().map(|s| s.as_str()).collect();
        origins.sort();
        assert_eq!(origins, ["store-a", "store-b"]);
        // Both sites pick the same newest: the earlier teaching.
        assert_eq!(a.newest(), b.newest());
        assert_eq!(a.newest()[0].goal.columns, 4);
    }

    #[test]
    fn equal_libraries_have_equal_fingerprints_and_the_index_names_what_is_held() {
        let mut a = ChainLibrary::default();
        let mut b = ChainLibrary::default();
        a.insert(version("cans", 1, "store-a", 2));
        a.insert(version("soap", 1, "hq", 1));
        b.insert(version("soap", 1, "hq", 1));
        assert_ne!(a.fingerprint(), b.fingerprint());
        let missing: Vec<_> = a.index().into_iter().filter(|e| !b.holds(e)).collect();
        assert_eq!(missing.len(), 1);
        b.insert(a.get(&missing[0]).unwrap().clone());
        assert_eq!(a.fingerprint(), b.fingerprint());
        assert_eq!(a.fingerprint().versions, 2);
    }

    #[test]
    fn a_repeat_changes_nothing() {
        let mut a = ChainLibrary::default();
        a.insert(version("cans", 1, "store-a", 2));
        let before = a.clone();
        assert_eq!(a.insert(version("cans", 1, "store-a", 2)), Merged::Known);
        assert_eq!(a.merge(&before), vec![Merged::Known]);
        assert_eq!((a, before.conflicts().len()), (before, 0));
    }

    fn any_version() -> impl Strategy<Value = ShelfProgram> {
        (0..3usize, 1..4u32, 0..3usize, 1..4u8)
            .prop_map(|(id, v, store, columns)| version(["cereal", "cans", "soap"][id], v, ["store-a", "store-b", "hq"][store], columns))
    }

    proptest! {
        /// However the versions are spread over sites, and in whatever order
        /// and grouping the sites merge, with repeats, they end up equal:
        /// the union of everything any site made.
        #[test]
        fn merging_is_a_union_whatever_the_order_and_the_repeats(
            made in proptest::collection::vec((any_version(), 0..3usize), 0..24),
            order in proptest::collection::vec((0..3usize, 0..3usize), 0..12),
        ) {
            let mut sites = vec![ChainLibrary::default(); 3];
            let mut everything = ChainLibrary::default();
            for (program, site) in &made {
                sites[*site].insert(program.clone());
                everything.insert(program.clone());
            }
            for (to, from) in order {
                let from = sites[from].clone();
                sites[to].merge(&from);
                sites[to].merge(&from);
            }
            // Then everyone exchanges with everyone (the link is back).
            for to in 0..3 {
                for from in 0..3 {
                    let from = sites[from].clone();
                    sites[to].merge(&from);
                }
            }
            for site in &sites {
                prop_assert_eq!(site, &everything);
            }
        }
    }
}
