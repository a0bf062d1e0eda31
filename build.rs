//! Build script: rebuild when a migration changes (`sqlx::migrate!` embeds them).
fn main() {
    // re-run when a migration is added or changed: sqlx::migrate! embeds the folder
    println!("cargo:rerun-if-changed=migrations");
}
