add_library(grasp_core
  src/body_distance.cc
  src/builtin_hands.cc
  src/collision.cc
  src/contact_jacobian.cc
  src/dexterity.cc
  src/evaluate.cc
  src/fit_solver.cc
  src/grasp_problem.cc
  src/grasp_quality.cc
  src/hand_model.cc
  src/human_mapping.cc
  src/inverse_kinematics.cc
  src/ipopt_solver.cc
  src/kinematics.cc
  src/penalty_solver.cc
  src/plan_types.cc
  src/planner.cc
  src/search/certified_search.cc
  src/search/finger_cells.cc
  src/pre_grasp.cc
  src/slsqp_solver.cc
  src/interior_point_solver.cc
  src/landmarks.cc
  src/object.cc
  src/status.cc
  src/urdf_loader.cc
  src/safe_text.cc
  src/validate.cc)
add_library(grasp::core ALIAS grasp_core)
target_include_directories(grasp_core
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_features(grasp_core PUBLIC cxx_std_17)
# Eigen is part of the public headers; Ipopt, NLopt, urdfdom and qhull stay behind the seam.
target_link_libraries(grasp_core PUBLIC Eigen3::Eigen
                      PRIVATE PkgConfig::IPOPT PkgConfig::NLOPT PkgConfig::URDFDOM Qhull::qhull_r)
set_target_properties(grasp_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
grasp_target_warnings(grasp_core)

# Installed as graspplan::core (find_package(graspplan)): the library and its public headers.
set_target_properties(grasp_core PROPERTIES EXPORT_NAME core)
install(TARGETS grasp_core EXPORT graspplanTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/grasp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
