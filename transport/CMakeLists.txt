# fadelink::transport: Fast DDS participants, QoS, link model, budget, statistics. The only
# layer that links fadelink::idl (generated DDS types).
fadelink_add_layer(transport STATIC
  src/clock.cc
  src/link_model.cc
  src/budget.cc
  src/stats.cc
  src/qos.cc
  src/dds_qos.cc
  src/idl_conversion.cc
  src/neighbour_table.cc
  src/delivery_queue.cc
  src/status_loop.cc
  src/participant.cc
  src/receive.cc
  src/codec_bridge.cc
  src/security.cc
  src/sender_identity.cc
  src/sequence_guard.cc
  src/receive_filter.cc
  src/dds_entities.cc
  src/testing/raw_publisher.cc
  src/testing/wire_tap.cc
)
target_link_libraries(fadelink_transport
  PUBLIC fadelink::core fadelink::codec
  PRIVATE fadelink::idl nlohmann_json::nlohmann_json Threads::Threads OpenSSL::Crypto)
# The QoS profiles are used by path: from the install tree when installed, else from here.
set(FADELINK_QOS_INSTALL_DIR "${CMAKE_INSTALL_FULL_DATADIR}/fadelink")
target_compile_definitions(fadelink_transport PRIVATE
  FADELINK_QOS_SOURCE_PATH="${CMAKE_CURRENT_SOURCE_DIR}/fadelink_qos.xml"
  FADELINK_QOS_INSTALL_PATH="${FADELINK_QOS_INSTALL_DIR}/fadelink_qos.xml")
install(FILES fadelink_qos.xml DESTINATION ${CMAKE_INSTALL_DATADIR}/fadelink)
