//! The `maps` binary.

fn main() {
    println!("maps");
}
