//! Golden images: a few augmentations' gallery strips, pinned as PNGs in tests/golden/.
//! Regenerate (after an intended change, and look at them) with
//! `MAPS_BLESS=1 cargo test -p maps-augment --test golden`.

mod common;

use std::path::PathBuf;

use maps_augment::gallery::{gallery, mosaic, GalleryRow};
use maps_augment::AugmentParams;
use maps_env::Observation;

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

fn read_png(path: &std::path::Path) -> (usize, usize, Vec<u8>) {
    let decoder = png::Decoder::new(
        std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    );
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.height as usize, info.width as usize, buf)
}

fn write_png(path: &std::path::Path, img: &Observation) {
    let file = std::fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(
        std::io::BufWriter::new(file),
        img.shape[1] as u32,
        img.shape[0] as u32,
    );
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()
        .unwrap()
        .write_image_data(&img.data)
        .unwrap();
}

fn check(world: &str, rows: &[GalleryRow], names: &[&str]) {
    let bless = std::env::var_os("MAPS_BLESS").is_some();
    for &name in names {
        let row = rows
            .iter()
            .find(|r| r.name == name)
            .unwrap_or_else(|| panic!("no row {name}"));
        let strip = mosaic(std::slice::from_ref(row), 1);
        let path = golden_dir().join(format!("{world}-{name}.png"));
        if bless {
            write_png(&path, &strip);
            continue;
        }
        let (h, w, data) = read_png(&path);
        assert_eq!([h, w], [strip.shape[0], strip.shape[1]], "{world} {name}");
        assert!(
            data == strip.data,
            "{world} {name} differs from {}; if intended, bless it (see the module docs)",
            path.display()
        );
    }
}

#[test]
fn macrogrid_golden_strips() {
    let rows = gallery(
        &mut || common::macrogrid(2),
        2,
        5,
        &AugmentParams::default(),
    )
    .unwrap();
    check(
        "macrogrid",
        &rows,
        &[
            "original",
            "sprite-swap",
            "sprite-set",
            "exterior-color-swap",
            "color-static",
            "floor-noise",
            "hflip",
        ],
    );
}

#[test]
fn microgrid_golden_strips() {
    let rows = gallery(
        &mut || common::microgrid(2),
        2,
        5,
        &AugmentParams::default(),
    )
    .unwrap();
    check(
        "microgrid",
        &rows,
        &["original", "exterior-noisy-color-swap", "occlusion"],
    );
}

#[test]
fn gallery_has_a_row_per_fitting_augmentation_and_changes_each() {
    let rows = gallery(
        &mut || common::macrogrid(3),
        3,
        6,
        &AugmentParams::default(),
    )
    .unwrap();
    assert_eq!(rows.len(), 18);
    assert!(rows
        .iter()
        .all(|r| r.frames.len() == 6 && r.frames[0].shape == [64, 64, 3]));
    let original = &rows[0].frames;
    // random-noop and random-action may leave a short episode untouched by chance.
    for r in rows[1..].iter().filter(|r| !r.name.starts_with("random-")) {
        assert!(&r.frames != original, "{} looks like the original", r.name);
    }
}

/// The `macrogrid-cpu` preset's size, DoorKey-5x5 in MacroGrid's render (40×40): the sprite
/// augmentations still redraw whole objects. The 8×8 tiles that differ from the original's
/// first frame: `sprite-set` redraws the agent, key, door and goal (4 tiles), `sprite-swap`
/// permutes the agent's, key's and door's sprites (this seed's draw is a 3-cycle: 3 tiles);
/// every other pixel stays.
#[test]
fn sprite_augmentations_redraw_whole_tiles_at_the_macrogrid_cpu_size() {
    let rows = gallery(
        &mut || common::doorkey(5, maps_env::doorkey::GridObs::Rgb, 3),
        3,
        2,
        &AugmentParams::default(),
    )
    .unwrap();
    let frame = |name: &str| {
        let row = rows.iter().find(|r| r.name == name).expect(name);
        assert_eq!(row.frames[0].shape, [40, 40, 3]);
        row.frames[0].data.clone()
    };
    let original = frame("original");
    let changed_tiles = |data: &[u8]| {
        let mut tiles = std::collections::BTreeSet::new();
        for (i, (a, b)) in data.iter().zip(&original).enumerate() {
            if a != b {
                let (y, x) = (i / (40 * 3), (i / 3) % 40);
                tiles.insert((y / 8, x / 8));
            }
        }
        tiles.len()
    };
    assert_eq!(changed_tiles(&frame("sprite-set")), 4);
    assert_eq!(changed_tiles(&frame("sprite-swap")), 3);
}
