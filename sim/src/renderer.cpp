// Off-screen renderer on OSMesa (llvmpipe): a GL 4.5 core context drawing into a framebuffer
// object with two colour attachments, RGB (lit, textured, shadowed) and R8UI (segment ids), so
// one pass gives both with exactly the same coverage. Meshes and textures are uploaded once;
// a frame is a shadow-map pass, the colour pass and the readback.
//
// The projection is built from the pinhole intrinsics with the image's y axis mapped to GL's
// window y, so row 0 of the GL framebuffer is the image's top row: glReadPixels returns the image
// top row first without a flip, and pixel (u, v) of Camera::project lands on pixel centre
// (u + 0.5, v + 0.5) of the window.
#include "ttvla/sim/renderer.h"

#include <GL/osmesa.h>
#include <GL/gl.h>
#include <GL/glext.h>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace ttvla::sim {

// ------------------------------------------------------------------------------------------------
// Camera

Camera Camera::look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const CameraIntrinsics& intrinsics) {
  const Eigen::Vector3d forward = (target - eye).normalized();
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  if (std::abs(forward.dot(up)) > 0.999) up = Eigen::Vector3d::UnitX();  // looking straight down
  const Eigen::Vector3d right = forward.cross(up).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  Camera camera;
  camera.intrinsics = intrinsics;
  camera.world_from_camera.linear().col(0) = right;
  camera.world_from_camera.linear().col(1) = down;
  camera.world_from_camera.linear().col(2) = forward;
  camera.world_from_camera.translation() = eye;
  return camera;
}

bool Camera::project(const Eigen::Vector3d& world_point, Eigen::Vector2d* pixel) const {
  const Eigen::Vector3d p = world_from_camera.inverse() * world_point;
  if (p.z() <= 0.0) return false;
  if (pixel)
    *pixel = Eigen::Vector2d(intrinsics.fx * p.x() / p.z() + intrinsics.cx, intrinsics.fy * p.y() / p.z() + intrinsics.cy);
  return true;
}

namespace {

// Clip from camera (OpenCV frame: x right, y down, z forward) for the pinhole intrinsics.
Eigen::Matrix4d projection_from_intrinsics(const CameraIntrinsics& k) {
  const double w = k.width, h = k.height, n = k.near_m, f = k.far_m;
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  m(0, 0) = 2.0 * k.fx / w;
  m(0, 2) = 2.0 * (k.cx + 0.5) / w - 1.0;
  m(1, 1) = 2.0 * k.fy / h;
  m(1, 2) = 2.0 * (k.cy + 0.5) / h - 1.0;
  m(2, 2) = (f + n) / (f - n);
  m(2, 3) = -2.0 * f * n / (f - n);
  m(3, 2) = 1.0;
  return m;
}

// Lighting work that varies slowly is done per vertex (ambient, half vector); per fragment: one
// texture fetch, 1, 2 or 4 bilinear shadow comparisons (2x2 PCF each; Lighting::shadow_taps, one
// program variant each), Lambert and specular. In llvmpipe the texture and shadow fetches are
// most of the fragment cost.
const char* kVertexShader = R"(#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec2 a_uv;
uniform mat4 u_clip_from_mesh;
uniform mat4 u_world_from_mesh;
uniform mat3 u_normal_world_from_mesh;
uniform mat4 u_light_clip_from_world;
uniform vec3 u_eye_world;
uniform vec3 u_to_light;
uniform vec3 u_sky;
uniform vec3 u_ground;
out vec3 v_normal;
out vec2 v_uv;
out vec3 v_light;
out vec3 v_half;
out vec3 v_ambient;
void main() {
  vec4 world = u_world_from_mesh * vec4(a_position, 1.0);
  vec3 n = normalize(u_normal_world_from_mesh * a_normal);
  v_normal = n;
  // Textures are uploaded top row first; mesh texture coordinates have v = 0 at the bottom row.
  v_uv = vec2(a_uv.x, 1.0 - a_uv.y);
  vec4 light = u_light_clip_from_world * world;
  v_light = light.xyz * 0.5 + 0.5;
  v_half = normalize(u_to_light + normalize(u_eye_world - world.xyz));
  v_ambient = mix(u_ground, u_sky, 0.5 + 0.5 * n.z);
  gl_Position = u_clip_from_mesh * vec4(a_position, 1.0);
}
)";

// Compiled with "#version 330 core" and "#define SHADOW_TAPS n" in front.
const char* kFragmentShader = R"(
in vec3 v_normal;
in vec2 v_uv;
in vec3 v_light;
in vec3 v_half;
in vec3 v_ambient;
uniform sampler2D u_texture;
uniform sampler2DShadow u_shadow_map;
uniform bool u_textured;
uniform bool u_shadows;
uniform vec3 u_color;
uniform vec3 u_to_light;
uniform vec3 u_key;
uniform float u_specular;
uniform float u_shadow_bias;
uniform float u_shadow_texel;
uniform uint u_segment;
layout(location = 0) out vec4 o_color;
layout(location = 1) out uint o_segment;
void main() {
  vec3 albedo = u_textured ? texture(u_texture, v_uv).rgb : u_color;
  vec3 n = normalize(v_normal);
  float lambert = max(dot(n, u_to_light), 0.0);
  float lit = 1.0;
  if (u_shadows) {
    vec3 p = vec3(v_light.xy, v_light.z - u_shadow_bias);
    float d = u_shadow_texel;
#if SHADOW_TAPS == 1
    lit = texture(u_shadow_map, p);
#elif SHADOW_TAPS == 2
    lit = 0.5 * (texture(u_shadow_map, p + vec3(-0.5 * d, -0.5 * d, 0.0)) + texture(u_shadow_map, p + vec3(0.5 * d, 0.5 * d, 0.0)));
#else
    lit = 0.25 * (texture(u_shadow_map, p + vec3(-d, -d, 0.0)) + texture(u_shadow_map, p + vec3(d, -d, 0.0)) +
                  texture(u_shadow_map, p + vec3(-d, d, 0.0)) + texture(u_shadow_map, p + vec3(d, d, 0.0)));
#endif
  }
  // Blinn-Phong with exponent 32 by repeated squaring (pow() is costly in llvmpipe).
  float s = max(dot(n, normalize(v_half)), 0.0);
  s *= s; s *= s; s *= s; s *= s; s *= s;
  float direct = lambert * lit;
  o_color = vec4(albedo * (v_ambient + u_key * direct) + u_key * (u_specular * s * min(1.0, 4.0 * direct)), 1.0);
  o_segment = u_segment;
}
)";

const char* kShadowVertexShader = R"(#version 330 core
layout(location = 0) in vec3 a_position;
uniform mat4 u_clip_from_mesh;
void main() { gl_Position = u_clip_from_mesh * vec4(a_position, 1.0); }
)";

const char* kShadowFragmentShader = R"(#version 330 core
void main() {}
)";

GLuint compile(GLenum type, const char* source, const char* name) {
  const GLuint shader = glCreateShader(type);
  glShaderSource(shader, 1, &source, nullptr);
  glCompileShader(shader);
  GLint ok = 0;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[2048];
    glGetShaderInfoLog(shader, sizeof log, nullptr, log);
    throw std::runtime_error(std::string("Renderer: cannot compile ") + name + ": " + log);
  }
  return shader;
}

GLuint link(const char* vertex, const char* fragment, const char* name) {
  const GLuint program = glCreateProgram();
  const GLuint vs = compile(GL_VERTEX_SHADER, vertex, name), fs = compile(GL_FRAGMENT_SHADER, fragment, name);
  glAttachShader(program, vs);
  glAttachShader(program, fs);
  glLinkProgram(program);
  glDeleteShader(vs);
  glDeleteShader(fs);
  GLint ok = 0;
  glGetProgramiv(program, GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[2048];
    glGetProgramInfoLog(program, sizeof log, nullptr, log);
    throw std::runtime_error(std::string("Renderer: cannot link ") + name + ": " + log);
  }
  return program;
}

void check_gl(const char* where) {
  const GLenum error = glGetError();
  if (error != GL_NO_ERROR) {
    char code[16];
    std::snprintf(code, sizeof code, "0x%04x", error);
    throw std::runtime_error(std::string("Renderer: GL error ") + code + " in " + where);
  }
}

Eigen::Matrix4f to_float(const Eigen::Matrix4d& m) { return m.cast<float>(); }

}  // namespace

// ------------------------------------------------------------------------------------------------
// Renderer

struct Renderer::Impl {
  int width = 0, height = 0;
  OSMesaContext context = nullptr;
  std::vector<uint8_t> default_buffer;  // OSMesa needs a bound buffer; drawing goes to the FBO

  GLuint fbo = 0, color_rb = 0, segment_rb = 0, depth_rb = 0;
  GLuint shadow_fbo = 0, shadow_texture = 0;
  int shadow_px = 0;
  GLuint shadow_program = 0;

  struct Uniforms {
    GLint clip_from_mesh, world_from_mesh, normal_world_from_mesh, light_clip_from_world, texture, shadow_map,
        textured, shadows, color, eye_world, to_light, key, sky, ground, specular, shadow_bias, shadow_texel, segment;
  };
  struct ColourProgram {
    GLuint id = 0;
    Uniforms u{};
  };
  std::map<int, ColourProgram> colour_programs;  // by shadow taps, built on first use
  GLint shadow_clip_from_mesh = -1;

  struct GpuMesh {
    GLuint vao = 0, vbo = 0, ebo = 0;
    GLsizei index_count = 0;
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // bounding sphere, mesh frame
    double radius_m = 0.0;
  };
  std::vector<std::pair<double, size_t>> draw_order;  // reused each frame
  std::vector<GpuMesh> meshes;
  std::vector<GLuint> textures;
  Lighting lighting;
  size_t last_triangles = 0;

  void make_current() {
    if (OSMesaGetCurrentContext() == context) return;
    if (!OSMesaMakeCurrent(context, default_buffer.data(), GL_UNSIGNED_BYTE, 1, 1))
      throw std::runtime_error("Renderer: OSMesaMakeCurrent failed");
  }

  void create_context() {
    // llvmpipe reads its thread count once, when the first context is created.
    setenv("LP_NUM_THREADS", "2", 0);
    if (const char* driver = std::getenv("GALLIUM_DRIVER")) {
      const std::string d = driver;
      if (d == "zink" || d == "swr")
        throw std::runtime_error("Renderer: GALLIUM_DRIVER=" + d + " crashes OSMesa here; unset it (llvmpipe is used)");
    }
    for (const auto& [major, minor] : {std::pair{4, 5}, std::pair{3, 3}}) {
      const int attribs[] = {OSMESA_FORMAT, OSMESA_RGBA, OSMESA_DEPTH_BITS, 0, OSMESA_STENCIL_BITS, 0,
                             OSMESA_ACCUM_BITS, 0, OSMESA_PROFILE, OSMESA_CORE_PROFILE,
                             OSMESA_CONTEXT_MAJOR_VERSION, major, OSMESA_CONTEXT_MINOR_VERSION, minor, 0};
      context = OSMesaCreateContextAttribs(attribs, nullptr);
      if (context) break;
    }
    if (!context) throw std::runtime_error("Renderer: OSMesaCreateContextAttribs failed for GL 4.5 and 3.3 core");
    default_buffer.assign(4, 0);
    make_current();
    const char* renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
    if (renderer && std::strstr(renderer, "softpipe"))
      spdlog::warn("Renderer: OSMesa runs on softpipe (~50x slower than llvmpipe): {}", renderer);
  }

  void create_framebuffers() {
    glGenFramebuffers(1, &fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, fbo);
    glGenRenderbuffers(1, &color_rb);
    glBindRenderbuffer(GL_RENDERBUFFER, color_rb);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, color_rb);
    glGenRenderbuffers(1, &segment_rb);
    glBindRenderbuffer(GL_RENDERBUFFER, segment_rb);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_R8UI, width, height);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT1, GL_RENDERBUFFER, segment_rb);
    glGenRenderbuffers(1, &depth_rb);
    glBindRenderbuffer(GL_RENDERBUFFER, depth_rb);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, width, height);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth_rb);
    const GLenum buffers[2] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1};
    glDrawBuffers(2, buffers);
    if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
      throw std::runtime_error("Renderer: colour framebuffer incomplete");
    check_gl("create_framebuffers");
  }

  void create_shadow_map(int px) {
    if (shadow_px == px) return;
    if (shadow_texture) glDeleteTextures(1, &shadow_texture);
    if (!shadow_fbo) glGenFramebuffers(1, &shadow_fbo);
    glGenTextures(1, &shadow_texture);
    glBindTexture(GL_TEXTURE_2D, shadow_texture);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_DEPTH_COMPONENT24, px, px, 0, GL_DEPTH_COMPONENT, GL_UNSIGNED_INT, nullptr);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_BORDER);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_BORDER);
    const float white[4] = {1, 1, 1, 1};  // outside the map: lit
    glTexParameterfv(GL_TEXTURE_2D, GL_TEXTURE_BORDER_COLOR, white);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_COMPARE_MODE, GL_COMPARE_REF_TO_TEXTURE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_COMPARE_FUNC, GL_LEQUAL);
    glBindFramebuffer(GL_FRAMEBUFFER, shadow_fbo);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_TEXTURE_2D, shadow_texture, 0);
    glDrawBuffer(GL_NONE);
    glReadBuffer(GL_NONE);
    if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
      throw std::runtime_error("Renderer: shadow framebuffer incomplete");
    shadow_px = px;
    check_gl("create_shadow_map");
  }

  const ColourProgram& colour_program(int taps) {
    auto found = colour_programs.find(taps);
    if (found != colour_programs.end()) return found->second;
    const std::string source = "#version 330 core\n#define SHADOW_TAPS " + std::to_string(taps) + "\n" + kFragmentShader;
    ColourProgram p;
    p.id = link(kVertexShader, source.c_str(), "colour shader");
    auto at = [&](const char* name) { return glGetUniformLocation(p.id, name); };
    p.u = {at("u_clip_from_mesh"), at("u_world_from_mesh"), at("u_normal_world_from_mesh"), at("u_light_clip_from_world"),
           at("u_texture"), at("u_shadow_map"), at("u_textured"), at("u_shadows"), at("u_color"), at("u_eye_world"),
           at("u_to_light"), at("u_key"), at("u_sky"), at("u_ground"), at("u_specular"), at("u_shadow_bias"),
           at("u_shadow_texel"), at("u_segment")};
    glUseProgram(p.id);
    glUniform1i(p.u.texture, 0);
    glUniform1i(p.u.shadow_map, 1);
    check_gl("colour_program");
    return colour_programs[taps] = p;
  }

  void create_programs() {
    colour_program(lighting.shadow_taps);
    shadow_program = link(kShadowVertexShader, kShadowFragmentShader, "shadow shader");
    shadow_clip_from_mesh = glGetUniformLocation(shadow_program, "u_clip_from_mesh");
    check_gl("create_programs");
  }

  // Orthographic light view around the shadow centre, in the same (x right, y down, z forward)
  // camera convention as the colour pass so both passes share the winding rule.
  Eigen::Matrix4d light_clip_from_world() const {
    const Eigen::Vector3d to_light = lighting.direction_to_light_world.cast<double>().normalized();
    const Eigen::Vector3d centre = lighting.shadow_center_world.cast<double>();
    const double r = lighting.shadow_radius_m, depth = 2.0 * r + 1.0;
    const Camera light = Camera::look_at(centre + to_light * (0.5 * depth), centre);
    Eigen::Matrix4d ortho = Eigen::Matrix4d::Identity();
    ortho(0, 0) = 1.0 / r;
    ortho(1, 1) = 1.0 / r;
    ortho(2, 2) = 2.0 / depth;
    ortho(2, 3) = -1.0;
    return ortho * light.world_from_camera.inverse().matrix();
  }

  const GpuMesh& mesh_of(const Drawable& d, size_t index) const {
    if (d.mesh < 0 || d.mesh >= static_cast<int>(meshes.size()))
      throw std::out_of_range("Renderer::render: drawable " + std::to_string(index) + " has mesh " + std::to_string(d.mesh) +
                              " (" + std::to_string(meshes.size()) + " meshes added)");
    if (d.texture >= static_cast<int>(textures.size()))
      throw std::out_of_range("Renderer::render: drawable " + std::to_string(index) + " has texture " +
                              std::to_string(d.texture) + " (" + std::to_string(textures.size()) + " textures added)");
    return meshes[d.mesh];
  }

  void shadow_pass(const std::vector<Drawable>& drawables, const Eigen::Matrix4d& light_clip) {
    create_shadow_map(lighting.shadow_map_px);
    glBindFramebuffer(GL_FRAMEBUFFER, shadow_fbo);
    glViewport(0, 0, shadow_px, shadow_px);
    glClear(GL_DEPTH_BUFFER_BIT);
    glUseProgram(shadow_program);
    // Back faces (seen from the light) into the map: surfaces facing the light do not shadow
    // themselves; the polygon offset covers thin parts.
    glCullFace(GL_FRONT);
    glEnable(GL_POLYGON_OFFSET_FILL);
    glPolygonOffset(1.5f, 2.0f);
    for (size_t i = 0; i < drawables.size(); ++i) {
      const GpuMesh& m = mesh_of(drawables[i], i);
      if (!drawables[i].casts_shadow) continue;
      const Eigen::Matrix4f clip = to_float(light_clip * drawables[i].world_from_mesh.matrix());
      glUniformMatrix4fv(shadow_clip_from_mesh, 1, GL_FALSE, clip.data());
      glBindVertexArray(m.vao);
      glDrawElements(GL_TRIANGLES, m.index_count, GL_UNSIGNED_INT, nullptr);
    }
    glDisable(GL_POLYGON_OFFSET_FILL);
    glCullFace(GL_BACK);
  }
};

Renderer::Renderer(int width, int height) : impl_(std::make_unique<Impl>()) {
  if (width <= 0 || height <= 0 || width > 8192 || height > 8192)
    throw std::invalid_argument("Renderer: bad size " + std::to_string(width) + "x" + std::to_string(height));
  impl_->width = width;
  impl_->height = height;
  impl_->create_context();
  impl_->create_framebuffers();
  impl_->create_programs();
  impl_->create_shadow_map(impl_->lighting.shadow_map_px);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glEnable(GL_CULL_FACE);
  glCullFace(GL_BACK);
  // Outward counter-clockwise triangles appear clockwise in window coordinates because the
  // projection maps the image's downward y to GL's window y (see the file comment).
  glFrontFace(GL_CW);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  check_gl("Renderer()");
  spdlog::debug("Renderer: {}x{}, {}", width, height, gl_info());
}

Renderer::~Renderer() {
  if (!impl_ || !impl_->context) return;
  impl_->make_current();
  for (auto& m : impl_->meshes) {
    glDeleteVertexArrays(1, &m.vao);
    glDeleteBuffers(1, &m.vbo);
    glDeleteBuffers(1, &m.ebo);
  }
  if (!impl_->textures.empty()) glDeleteTextures(GLsizei(impl_->textures.size()), impl_->textures.data());
  OSMesaDestroyContext(impl_->context);
}

int Renderer::width() const { return impl_->width; }
int Renderer::height() const { return impl_->height; }
size_t Renderer::last_triangle_count() const { return impl_->last_triangles; }
void Renderer::set_lighting(const Lighting& lighting) {
  if (lighting.shadow_map_px < 16 || lighting.shadow_map_px > 8192)
    throw std::invalid_argument("Renderer::set_lighting: shadow_map_px must be in 16..8192");
  if (lighting.shadow_taps != 1 && lighting.shadow_taps != 2 && lighting.shadow_taps != 4)
    throw std::invalid_argument("Renderer::set_lighting: shadow_taps must be 1, 2 or 4");
  if (!(lighting.shadow_radius_m > 0)) throw std::invalid_argument("Renderer::set_lighting: shadow_radius_m must be > 0");
  if (!(lighting.direction_to_light_world.norm() > 0))
    throw std::invalid_argument("Renderer::set_lighting: direction_to_light_world must be non-zero");
  impl_->lighting = lighting;
}
const Lighting& Renderer::lighting() const { return impl_->lighting; }

std::string Renderer::gl_info() const {
  impl_->make_current();
  const char* version = reinterpret_cast<const char*>(glGetString(GL_VERSION));
  const char* renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
  const char* threads = std::getenv("LP_NUM_THREADS");
  return std::string("GL ") + (version ? version : "?") + ", " + (renderer ? renderer : "?") +
         ", LP_NUM_THREADS=" + (threads ? threads : "(unset)");
}

int Renderer::add_mesh(const MeshData& mesh) {
  const size_t n = mesh.vertex_count();
  if (mesh.positions.size() != 3 * n || n == 0) throw std::invalid_argument("Renderer::add_mesh: no vertices or a partial xyz");
  if (mesh.normals.size() != 3 * n)
    throw std::invalid_argument("Renderer::add_mesh: " + std::to_string(mesh.normals.size() / 3) + " normals for " +
                                std::to_string(n) + " vertices");
  if (!mesh.uvs.empty() && mesh.uvs.size() != 2 * n)
    throw std::invalid_argument("Renderer::add_mesh: " + std::to_string(mesh.uvs.size() / 2) + " uvs for " +
                                std::to_string(n) + " vertices");
  if (mesh.indices.empty() || mesh.indices.size() % 3 != 0)
    throw std::invalid_argument("Renderer::add_mesh: index count must be a positive multiple of 3");
  for (uint32_t index : mesh.indices)
    if (index >= n) throw std::invalid_argument("Renderer::add_mesh: index " + std::to_string(index) + " out of range");
  impl_->make_current();
  // Interleaved position, normal, uv: 32 bytes a vertex.
  std::vector<float> interleaved(8 * n);
  for (size_t i = 0; i < n; ++i) {
    float* v = &interleaved[8 * i];
    std::memcpy(v, &mesh.positions[3 * i], 3 * sizeof(float));
    std::memcpy(v + 3, &mesh.normals[3 * i], 3 * sizeof(float));
    v[6] = mesh.uvs.empty() ? 0.0f : mesh.uvs[2 * i];
    v[7] = mesh.uvs.empty() ? 0.0f : mesh.uvs[2 * i + 1];
  }
  Impl::GpuMesh gpu;
  glGenVertexArrays(1, &gpu.vao);
  glBindVertexArray(gpu.vao);
  glGenBuffers(1, &gpu.vbo);
  glBindBuffer(GL_ARRAY_BUFFER, gpu.vbo);
  glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(interleaved.size() * sizeof(float)), interleaved.data(), GL_STATIC_DRAW);
  glGenBuffers(1, &gpu.ebo);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, gpu.ebo);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, GLsizeiptr(mesh.indices.size() * sizeof(uint32_t)), mesh.indices.data(),
               GL_STATIC_DRAW);
  const GLsizei stride = 8 * sizeof(float);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, stride, reinterpret_cast<void*>(0));
  glEnableVertexAttribArray(1);
  glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, stride, reinterpret_cast<void*>(3 * sizeof(float)));
  glEnableVertexAttribArray(2);
  glVertexAttribPointer(2, 2, GL_FLOAT, GL_FALSE, stride, reinterpret_cast<void*>(6 * sizeof(float)));
  glBindVertexArray(0);
  gpu.index_count = GLsizei(mesh.indices.size());
  Eigen::AlignedBox3d box;
  for (size_t i = 0; i < n; ++i) box.extend(Eigen::Vector3f(&mesh.positions[3 * i]).cast<double>());
  gpu.centre = box.center();
  gpu.radius_m = 0.5 * box.diagonal().norm();
  check_gl("add_mesh");
  impl_->meshes.push_back(gpu);
  return int(impl_->meshes.size() - 1);
}

int Renderer::add_texture(const cv::Mat& rgb8) {
  if (rgb8.empty() || rgb8.depth() != CV_8U || (rgb8.channels() != 3 && rgb8.channels() != 1))
    throw std::invalid_argument("Renderer::add_texture: expects an 8-bit RGB (CV_8UC3) or grey image");
  cv::Mat rgb;
  if (rgb8.channels() == 1)
    cv::cvtColor(rgb8, rgb, cv::COLOR_GRAY2RGB);
  else
    rgb = rgb8.isContinuous() ? rgb8 : rgb8.clone();
  impl_->make_current();
  GLuint texture = 0;
  glGenTextures(1, &texture);
  glBindTexture(GL_TEXTURE_2D, texture);
  // Stored RGBA: llvmpipe samples 4-byte texels faster than packed RGB.
  cv::Mat rgba;
  cv::cvtColor(rgb, rgba, cv::COLOR_RGB2RGBA);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA8, rgba.cols, rgba.rows, 0, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data);
  glGenerateMipmap(GL_TEXTURE_2D);
  // Bilinear within the nearest mip level: trilinear costs ~10% of a frame in llvmpipe for no
  // visible difference at these texel densities.
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_NEAREST);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_REPEAT);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_REPEAT);
  check_gl("add_texture");
  impl_->textures.push_back(texture);
  return int(impl_->textures.size() - 1);
}

int Renderer::add_texture_file(const std::string& path) {
  const cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
  if (bgr.empty()) throw std::runtime_error("Renderer::add_texture_file: cannot read image '" + path + "'");
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return add_texture(rgb);
}

void Renderer::render(const Camera& camera, const std::vector<Drawable>& drawables, uint8_t* rgb_out,
                      uint8_t* segment_out) {
  Impl& im = *impl_;
  if (rgb_out == nullptr) throw std::invalid_argument("Renderer::render: rgb_out is null");
  if (camera.intrinsics.width != im.width || camera.intrinsics.height != im.height)
    throw std::invalid_argument("Renderer::render: camera is " + std::to_string(camera.intrinsics.width) + "x" +
                                std::to_string(camera.intrinsics.height) + ", renderer " + std::to_string(im.width) + "x" +
                                std::to_string(im.height));
  im.make_current();
  const Lighting& light = im.lighting;
  const Eigen::Matrix4d light_clip = im.light_clip_from_world();
  if (light.shadows) im.shadow_pass(drawables, light_clip);

  glBindFramebuffer(GL_FRAMEBUFFER, im.fbo);
  glViewport(0, 0, im.width, im.height);
  // The segment attachment is written only when asked for.
  const GLenum with_segments[2] = {GL_COLOR_ATTACHMENT0, GL_COLOR_ATTACHMENT1};
  const GLenum colour_only[2] = {GL_COLOR_ATTACHMENT0, GL_NONE};
  glDrawBuffers(2, segment_out ? with_segments : colour_only);
  const float background[4] = {light.background_rgb.x(), light.background_rgb.y(), light.background_rgb.z(), 1.0f};
  glClearBufferfv(GL_COLOR, 0, background);
  if (segment_out) {
    const GLuint zero[4] = {kSegmentBackground, 0, 0, 0};
    glClearBufferuiv(GL_COLOR, 1, zero);
  }
  glClear(GL_DEPTH_BUFFER_BIT);

  const Impl::ColourProgram& program = im.colour_program(light.shadow_taps);
  const Impl::Uniforms& u = program.u;
  glUseProgram(program.id);
  const Eigen::Matrix4d clip_from_world =
      projection_from_intrinsics(camera.intrinsics) * camera.world_from_camera.inverse().matrix();
  const Eigen::Vector3f eye = camera.world_from_camera.translation().cast<float>();
  const Eigen::Vector3f to_light = light.direction_to_light_world.normalized();
  const Eigen::Matrix4f light_clip_f = to_float(light_clip);
  glUniformMatrix4fv(u.light_clip_from_world, 1, GL_FALSE, light_clip_f.data());
  glUniform3fv(u.eye_world, 1, eye.data());
  glUniform3fv(u.to_light, 1, to_light.data());
  glUniform3fv(u.key, 1, light.key_rgb.data());
  glUniform3fv(u.sky, 1, light.ambient_sky_rgb.data());
  glUniform3fv(u.ground, 1, light.ambient_ground_rgb.data());
  glUniform1f(u.specular, light.specular);
  glUniform1i(u.shadows, light.shadows ? 1 : 0);
  glUniform1f(u.shadow_texel, 1.0f / float(im.shadow_px));
  // Depth bias of ~1.5 shadow-map texels in light-space depth units (the map spans 2r + 1 m).
  glUniform1f(u.shadow_bias, float(1.5 * 2.0 * light.shadow_radius_m / im.shadow_px / (2.0 * light.shadow_radius_m + 1.0)));
  glActiveTexture(GL_TEXTURE1);
  glBindTexture(GL_TEXTURE_2D, im.shadow_texture);
  glActiveTexture(GL_TEXTURE0);

  // Near to far by each drawable's far extent (bounding-sphere centre depth + radius), so the
  // table comes last and llvmpipe's early depth test skips shading hidden table pixels. The
  // order is a pure function of the scene: renders stay deterministic.
  const Eigen::Isometry3d camera_from_world = camera.world_from_camera.inverse();
  im.draw_order.clear();
  for (size_t i = 0; i < drawables.size(); ++i) {
    const Impl::GpuMesh& m = im.mesh_of(drawables[i], i);
    const double depth = (camera_from_world * (drawables[i].world_from_mesh * m.centre)).z();
    im.draw_order.emplace_back(depth + m.radius_m, i);
  }
  std::stable_sort(im.draw_order.begin(), im.draw_order.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  size_t triangles = 0;
  for (const auto& [key, i] : im.draw_order) {
    const Drawable& d = drawables[i];
    const Impl::GpuMesh& m = im.mesh_of(d, i);
    const Eigen::Matrix4d world_from_mesh = d.world_from_mesh.matrix();
    const Eigen::Matrix4f clip = to_float(clip_from_world * world_from_mesh);
    const Eigen::Matrix4f world = to_float(world_from_mesh);
    const Eigen::Matrix3f normal_matrix = d.world_from_mesh.linear().inverse().transpose().cast<float>();
    glUniformMatrix4fv(u.clip_from_mesh, 1, GL_FALSE, clip.data());
    glUniformMatrix4fv(u.world_from_mesh, 1, GL_FALSE, world.data());
    glUniformMatrix3fv(u.normal_world_from_mesh, 1, GL_FALSE, normal_matrix.data());
    glUniform1i(u.textured, d.texture >= 0 ? 1 : 0);
    if (d.texture >= 0) glBindTexture(GL_TEXTURE_2D, im.textures[d.texture]);
    glUniform3fv(u.color, 1, d.color_rgb.data());
    glUniform1ui(u.segment, d.segment_id);
    glBindVertexArray(m.vao);
    glDrawElements(GL_TRIANGLES, m.index_count, GL_UNSIGNED_INT, nullptr);
    triangles += size_t(m.index_count) / 3;
  }
  glBindVertexArray(0);
  im.last_triangles = triangles;

  // Row 0 of the framebuffer is the image's top row (see the file comment): no flip.
  glReadBuffer(GL_COLOR_ATTACHMENT0);
  glReadPixels(0, 0, im.width, im.height, GL_RGB, GL_UNSIGNED_BYTE, rgb_out);
  if (segment_out) {
    glReadBuffer(GL_COLOR_ATTACHMENT1);
    glReadPixels(0, 0, im.width, im.height, GL_RED_INTEGER, GL_UNSIGNED_BYTE, segment_out);
  }
  check_gl("render");
}

}  // namespace ttvla::sim
