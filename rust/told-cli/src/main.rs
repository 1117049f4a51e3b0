fn main() {
    println!("told {}", env!("CARGO_PKG_VERSION"));
}
