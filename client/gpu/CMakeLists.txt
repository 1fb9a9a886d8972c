# cvbar_gpu: the Vulkan layer under the renderer: instance (validation),
# device and queue, buffers, images, samplers, descriptor pools, compute and
# graphics pipelines from SPIR-V, and the one owning handle type they all use
# (vulkan_handle.h). Knows nothing of volumes or stages.
cvbar_add_library(cvbar_gpu
  SRCS vulkan_check.cc vulkan_handle.cc vulkan_instance.cc vulkan_device.cc vulkan_buffer.cc
       vulkan_image.cc vulkan_sampler.cc vulkan_descriptor_pool.cc pipeline_layout.cc
       compute_pipeline.cc graphics_pipeline.cc
  PUBLIC_LINK_LIBS cvbar_base Vulkan::Vulkan)
