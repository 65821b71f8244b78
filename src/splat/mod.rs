pub mod sh;
