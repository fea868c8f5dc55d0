"""The project's FMUs: the FMI 2.0 layer written once in C (`fmus/native`), the generated
value-reference tables and modelDescription (`native_codegen`), and the build (`make fmus`);
`slave_support` and `shift_controller` remain for pythonfmu-built components."""
