"""What both sides use, codegen and runtime, and which imports neither: the progress output."""
