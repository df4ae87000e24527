# Writes OUT, a C++ source defining ttvla::record::detail::kContractIdl = the text of IDL.
file(READ ${IDL} text)
file(WRITE ${OUT} "// Generated from idl/ttvla.idl by common/record/embed_idl.cmake: do not edit.\n"
                  "namespace ttvla::record::detail {\n"
                  "extern const char* const kContractIdl;\n"
                  "const char* const kContractIdl = R\"ttvla_idl(${text})ttvla_idl\";\n"
                  "}  // namespace ttvla::record::detail\n")
