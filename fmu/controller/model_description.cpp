// Writes the controller FMU's modelDescription.xml from the table of variables.hpp:
// phrod_fmu_phrod_controller_description OUT.xml [SOURCE_FILE...]
// (fmu/common/model_description.cpp).
#include "model_description.hpp"
#include "variables.hpp"

int main(int argc, char** argv) {
  return phrod::fmu::write_model_description(phrod::fmu::kControllerModel, argc, argv);
}
