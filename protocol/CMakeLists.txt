vlic_module(protocol
  src/json_reader.cpp
  src/fields.cpp
  src/request_readers.cpp
  src/request_codec.cpp
  src/reply_codec.cpp
  src/frame_codec.cpp
  src/view_codec.cpp)
target_link_libraries(vlic_protocol PRIVATE nlohmann_json::nlohmann_json)
