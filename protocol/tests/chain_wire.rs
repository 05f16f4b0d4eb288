//! The chain's wire (what one site sends another) pinned by golden bytes,
//! and its bounds enforced on decoding.

use protocol::*;

/// Pins the chain's wire: what one site sends another.
#[test]
fn golden_bytes_pin_the_chain_wire() {
    use protocol::messages::site_to_site::*;
    let announce = SiteMessage::Announce(SiteAnnounce {
        site: StoreId::new("s1").unwrap(),
        sent_ms: 300,
        library: LibraryFingerprint { versions: 2, digest: [7; 32] },
        prior_revision: 1,
        summaries: vec![],
    });
    let mut expected = vec![b'S', b'F', 4, 0, 2, b's', b'1', 0xac, 0x02, 2];
    expected.extend([7u8; 32]);
    expected.extend([1, 0]);
    assert_eq!(encode(&announce), expected);
    assert_eq!(encode(&SiteQuery::Index), [b'S', b'F', 4, 0]);
    assert_eq!(encode(&SiteQuery::Prior), [b'S', b'F', 4, 2]);
    // A forged index past its bound is refused whole.
    let too_many = SiteReply::Index(vec![VersionDigest { program: ProgramId::new("p").unwrap(), version: 1, digest: [0; 32] }; MAX_INDEX_ENTRIES + 1]);
    assert!(decode_valid::<SiteReply>(&encode(&too_many)).is_err());
}
