vlic_module(protocol src/codec.cpp src/json_reader.cpp src/request_readers.cpp)
target_link_libraries(vlic_protocol PRIVATE nlohmann_json::nlohmann_json)
