//! Prints one seeded fleet request as JSON, for `amr-planner fleet-solve` by hand:
//! `cargo run --release --example fleet_instance -- K N C SEED` (the speed targets'
//! shape, benches/common/fleet.rs) or `-- random SEED` (the quality table's fleets).

#[path = "../benches/common/mod.rs"]
mod common;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize| args[i].parse::<u64>().expect("a number");
    let req = if args.first().map(String::as_str) == Some("random") {
        common::fleet::random_fleet(num(1))
    } else {
        common::fleet::sized_fleet(num(0) as usize, num(1) as usize, num(2) as usize, num(3))
    };
    println!("{req}");
}
