fn main() {
    let frame: Vec<u8> = (0..210 * 160 * 3).map(|i| (i * 7 % 251) as u8).collect();
    let which = std::env::args().nth(1).unwrap();
    let (dst, n) = match which.as_str() { "rows" => ([64, 160], 10000), "cols" => ([210, 64], 10000), _ => ([64, 64], 10000) };
    let mut r = maps_gym::AreaResize::new([210, 160], dst, 3);
    let mut acc = 0u64;
    for _ in 0..n { acc += r.apply(&frame)[5] as u64; }
    println!("{acc}");
}
