//! [`ChainStorage`] on sled: tree `adopted` (program version keys, empty
//! values), `siblings` (program version key, then the content digest) and
//! `site_counts` (site ids).

use protocol::messages::site_to_site::SiteCounts;
use protocol::{ProgramRef, ShelfProgram, Validate};

use crate::chain::ChainStorage;
use crate::sled_store::{encode, SledStorage};
use crate::{Result, Storage};

impl ChainStorage for SledStorage {
    fn adopt_program(&self, program: &ShelfProgram) -> Result<()> {
        self.put_program(program)?;
        let marker = encode(&program.reference());
        self.commit(&self.tree("adopted")?, &[(Self::program_key(&program.id, program.version), Some(marker))])
    }

    fn adopted_programs(&self) -> Result<Vec<ProgramRef>> {
        self.decode_all("adopted", self.tree("adopted")?.iter())
    }

    fn put_sibling(&self, program: &ShelfProgram, digest: &[u8; 32]) -> Result<()> {
        program.validate()?;
        let mut key = Self::program_key(&program.id, program.version);
        key.extend_from_slice(digest);
        self.commit(&self.tree("siblings")?, &[(key, Some(encode(program)))])
    }

    fn siblings(&self) -> Result<Vec<ShelfProgram>> {
        self.decode_all("siblings", self.tree("siblings")?.iter())
    }

    fn put_site_counts(&self, counts: &SiteCounts) -> Result<()> {
        counts.validate()?;
        self.commit(&self.tree("site_counts")?, &[(counts.site.as_str().as_bytes().to_vec(), Some(encode(counts)))])
    }

    fn site_counts(&self) -> Result<Vec<SiteCounts>> {
        self.decode_all("site_counts", self.tree("site_counts")?.iter())
    }
}
